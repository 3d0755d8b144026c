//! The client end of the operator protocol, used by `scpcal ctl` and by the demo that drives a
//! campaign through the same door an operator uses.

use super::lines::{Line, LineReader};
use super::protocol::{ErrorCode, Reply, Request, RequestBody, StreamLine, WireError};
use super::token::Token;
use crate::daemon::api::Command;
use serde_json::Value;
use std::fmt;
use std::io;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpStream, ToSocketAddrs};
use tokio::time::timeout;

/// Replies can be far longer than requests (history, results); this still bounds a broken server.
pub const MAX_REPLY_BYTES: usize = 16 << 20;
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// Longer than the server's default engine timeout, so the server's answer arrives first.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(45);

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("cannot connect to {addr}: {source}")]
    Connect {
        addr: String,
        #[source]
        source: io::Error,
    },
    #[error("no connection to {addr} within {CONNECT_TIMEOUT:?}")]
    ConnectTimeout { addr: String },
    #[error("operator connection: {0}")]
    Io(#[from] io::Error),
    #[error("no reply within {0:?}")]
    Timeout(Duration),
    #[error("the daemon closed the connection")]
    Closed,
    #[error("a line from the daemon is longer than {MAX_REPLY_BYTES} bytes")]
    TooLong,
    #[error("unreadable line from the daemon: {0}")]
    BadLine(String),
    #[error("reply to request {expected} carries id {got}")]
    WrongId { expected: u64, got: String },
    /// The daemon answered with an error.
    #[error("{}: {}", code_name(.0.code), .0.message)]
    Refused(WireError),
}

fn code_name(code: ErrorCode) -> String {
    serde_json::to_value(code)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{code:?}"))
}

/// One connection to the operator port, answering one request at a time.
pub struct OperatorClient {
    reader: LineReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
    token: Option<Token>,
    next_id: u64,
    reply_timeout: Duration,
}

impl fmt::Debug for OperatorClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OperatorClient")
            .field("token", &self.token)
            .field("next_id", &self.next_id)
            .finish_non_exhaustive()
    }
}

impl OperatorClient {
    pub async fn connect<A: ToSocketAddrs + fmt::Display>(
        addr: A,
    ) -> Result<OperatorClient, ClientError> {
        let name = addr.to_string();
        let stream = match timeout(CONNECT_TIMEOUT, TcpStream::connect(addr)).await {
            Ok(Ok(stream)) => stream,
            Ok(Err(source)) => return Err(ClientError::Connect { addr: name, source }),
            Err(_) => return Err(ClientError::ConnectTimeout { addr: name }),
        };
        let _ = stream.set_nodelay(true);
        let (reader, writer) = stream.into_split();
        Ok(OperatorClient {
            reader: LineReader::new(reader, MAX_REPLY_BYTES),
            writer,
            token: None,
            next_id: 1,
            reply_timeout: DEFAULT_REPLY_TIMEOUT,
        })
    }

    /// Sends `token` with every command that needs it.
    pub fn with_token(mut self, token: Option<Token>) -> Self {
        self.token = token;
        self
    }

    pub fn with_reply_timeout(mut self, reply_timeout: Duration) -> Self {
        self.reply_timeout = reply_timeout;
        self
    }

    /// Runs one command: its result, or [`ClientError::Refused`] with the daemon's error.
    pub async fn call(&mut self, command: Command) -> Result<Value, ClientError> {
        self.request(RequestBody::Command(command))
            .await?
            .into_result()
            .map_err(ClientError::Refused)
    }

    /// Sends one request and returns the reply as it came (what `ctl --json` prints).
    pub async fn request(&mut self, body: RequestBody) -> Result<Reply, ClientError> {
        let id = self.next_id;
        self.next_id += 1;
        let token = match &body {
            RequestBody::Command(command) if command.needs_token() => {
                self.token.as_ref().map(|t| t.expose().to_owned())
            }
            _ => None,
        };
        let request = Request {
            id: Some(Value::from(id)),
            token,
            body,
        };
        self.writer.write_all(&request.to_line()).await?;
        let line = self.read_line().await?;
        let reply: Reply =
            serde_json::from_slice(&line).map_err(|e| ClientError::BadLine(e.to_string()))?;
        match &reply.id {
            Some(got) if got.as_u64() == Some(id) => Ok(reply),
            // Errors the server sends before closing carry no id.
            None if !reply.ok => Ok(reply),
            got => Err(ClientError::WrongId {
                expected: id,
                got: got
                    .as_ref()
                    .map_or_else(|| "none".to_owned(), Value::to_string),
            }),
        }
    }

    /// Turns this connection into an event stream.
    pub async fn subscribe(mut self) -> Result<Subscription, ClientError> {
        self.request(RequestBody::Subscribe)
            .await?
            .into_result()
            .map_err(ClientError::Refused)?;
        Ok(Subscription {
            reader: self.reader,
            _writer: self.writer,
        })
    }

    async fn read_line(&mut self) -> Result<bytes::Bytes, ClientError> {
        match timeout(self.reply_timeout, self.reader.next_line()).await {
            Err(_) => Err(ClientError::Timeout(self.reply_timeout)),
            Ok(line) => match line? {
                Line::Complete(line) => Ok(line),
                Line::TooLong => Err(ClientError::TooLong),
                Line::Eof => Err(ClientError::Closed),
            },
        }
    }
}

/// The event stream of a subscribed connection.
#[derive(Debug)]
pub struct Subscription {
    reader: LineReader<OwnedReadHalf>,
    /// Kept open: dropping it would half-close the connection, which the server takes as goodbye.
    _writer: OwnedWriteHalf,
}

impl Subscription {
    /// The next line, or `None` when the daemon closed the stream. Waits as long as it takes.
    pub async fn next(&mut self) -> Result<Option<StreamLine>, ClientError> {
        match self.reader.next_line().await? {
            Line::Complete(line) => StreamLine::parse(&line)
                .map(Some)
                .map_err(|e| ClientError::BadLine(e.to_string())),
            Line::TooLong => Err(ClientError::TooLong),
            Line::Eof => Ok(None),
        }
    }
}
