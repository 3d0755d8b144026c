//! A client speaking raw lines to the operator port, as any program may: the one the operator
//! tests share (the server's replies are read as JSON lines; what is sent is bytes, so a test
//! can send anything).

use super::PATIENCE;
use serde_json::Value;
use std::net::SocketAddr;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::TcpStream;
use tokio::time::timeout;

/// One raw connection, reading lines as the server sends them.
pub struct Raw {
    pub reader: BufReader<OwnedReadHalf>,
    pub writer: OwnedWriteHalf,
}

impl Raw {
    pub async fn connect(addr: SocketAddr) -> Raw {
        let stream = timeout(PATIENCE, TcpStream::connect(addr))
            .await
            .expect("connect in time")
            .expect("connect");
        let (reader, writer) = stream.into_split();
        Raw {
            reader: BufReader::new(reader),
            writer,
        }
    }

    /// Connects until the server takes the connection and serves a `status` on it (a slot a
    /// closed connection freed is noticed asynchronously).
    pub async fn connect_when_free(addr: SocketAddr) -> Raw {
        timeout(PATIENCE, async {
            loop {
                let mut raw = Raw::connect(addr).await;
                raw.send(b"{\"cmd\":\"status\"}\n").await;
                match raw.line().await {
                    Some(reply) if reply["ok"] == true => return raw,
                    _ => tokio::time::sleep(std::time::Duration::from_millis(20)).await,
                }
            }
        })
        .await
        .expect("a slot frees up")
    }

    /// Sends bytes; whether they were written (a server that already closed may refuse them).
    pub async fn send(&mut self, bytes: &[u8]) -> bool {
        self.writer.write_all(bytes).await.is_ok()
    }

    /// The next line as JSON, or `None` once the server closed the connection.
    pub async fn line(&mut self) -> Option<Value> {
        let mut line = String::new();
        let n = timeout(PATIENCE, self.reader.read_line(&mut line))
            .await
            .expect("a line or the end in time")
            .unwrap_or(0);
        (n > 0).then(|| serde_json::from_str(&line).unwrap_or_else(|e| panic!("{line}: {e}")))
    }

    /// Sends one request line and returns the reply line.
    pub async fn reply(&mut self, request: &str) -> Value {
        assert!(
            self.send(format!("{request}\n").as_bytes()).await,
            "send {request}"
        );
        self.line().await.expect("a reply")
    }

    /// Sends `line` (any bytes) and a newline, and returns the reply line.
    pub async fn exchange(&mut self, line: &[u8]) -> Value {
        assert!(self.send(line).await && self.send(b"\n").await, "send");
        self.line().await.expect("a reply")
    }

    /// Whether the next thing the server does is to close the connection.
    pub async fn closed(&mut self) -> bool {
        self.line().await.is_none()
    }

    /// Whether the server closes the connection, reading whatever comes first; `false` if it
    /// is still open after [`PATIENCE`].
    pub async fn closes(&mut self) -> bool {
        let mut scratch = vec![0u8; 64 * 1024];
        loop {
            match timeout(PATIENCE, self.reader.read(&mut scratch)).await {
                Err(_) => return false,
                Ok(Ok(0) | Err(_)) => return true,
                Ok(Ok(_)) => continue,
            }
        }
    }
}

/// A reply's error code, or `""` if it has none.
pub fn code(reply: &Value) -> &str {
    reply["error"]["code"].as_str().unwrap_or("")
}
