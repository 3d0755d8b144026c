//! Opening the byte stream the client speaks over: TCP, a serial port, or anything that
//! implements `AsyncRead + AsyncWrite` (tests use `tokio::io::duplex`).
//!
//! The client holds a [`Connector`], not a stream, because it must be able to reopen the link
//! on its own after a disconnect.

use super::config::{DataBits, FlowControl, Parity, StopBits};
use std::future::Future;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio_serial::{SerialPort, SerialPortBuilderExt, SerialStream};

/// Something that can (re)open a link to the robot-side program.
pub trait Connector: Send {
    type Stream: AsyncRead + AsyncWrite + Unpin + Send;

    /// Opens a fresh stream. The client bounds this with its connect timeout.
    fn connect(&mut self) -> impl Future<Output = io::Result<Self::Stream>> + Send;

    /// Where this connects to, for errors and logs.
    fn endpoint(&self) -> String;
}

/// TCP to `host:port`.
#[derive(Debug, Clone)]
pub struct TcpConnector {
    pub address: String,
}

impl Connector for TcpConnector {
    type Stream = TcpStream;

    async fn connect(&mut self) -> io::Result<TcpStream> {
        let stream = TcpStream::connect(self.address.as_str()).await?;
        // Requests are single short lines: send each at once.
        stream.set_nodelay(true)?;
        Ok(stream)
    }

    fn endpoint(&self) -> String {
        format!("tcp://{}", self.address)
    }
}

/// An RS-232 port opened by path with explicit line settings.
#[derive(Debug, Clone)]
pub struct SerialConnector {
    pub port: String,
    pub baud: u32,
    pub data_bits: DataBits,
    pub parity: Parity,
    pub stop_bits: StopBits,
    pub flow_control: FlowControl,
}

impl SerialConnector {
    /// 8N1 without flow control, the usual robot-controller setting.
    pub fn new_8n1(port: impl Into<String>, baud: u32) -> Self {
        SerialConnector {
            port: port.into(),
            baud,
            data_bits: DataBits::Eight,
            parity: Parity::None,
            stop_bits: StopBits::One,
            flow_control: FlowControl::None,
        }
    }

    fn open(&self) -> io::Result<SerialStream> {
        let builder = tokio_serial::new(self.port.as_str(), self.baud)
            .data_bits(match self.data_bits {
                DataBits::Five => tokio_serial::DataBits::Five,
                DataBits::Six => tokio_serial::DataBits::Six,
                DataBits::Seven => tokio_serial::DataBits::Seven,
                DataBits::Eight => tokio_serial::DataBits::Eight,
            })
            .parity(match self.parity {
                Parity::None => tokio_serial::Parity::None,
                Parity::Odd => tokio_serial::Parity::Odd,
                Parity::Even => tokio_serial::Parity::Even,
            })
            .stop_bits(match self.stop_bits {
                StopBits::One => tokio_serial::StopBits::One,
                StopBits::Two => tokio_serial::StopBits::Two,
            })
            .flow_control(match self.flow_control {
                FlowControl::None => tokio_serial::FlowControl::None,
                FlowControl::Software => tokio_serial::FlowControl::Software,
                FlowControl::Hardware => tokio_serial::FlowControl::Hardware,
            });
        let port = builder.open_native_async().map_err(io::Error::from)?;
        // Whatever sat in the driver's buffers belongs to an earlier conversation.
        port.clear(tokio_serial::ClearBuffer::All)
            .map_err(io::Error::from)?;
        Ok(port)
    }
}

impl Connector for SerialConnector {
    type Stream = SerialStream;

    async fn connect(&mut self) -> io::Result<SerialStream> {
        self.open()
    }

    fn endpoint(&self) -> String {
        format!("serial://{}@{}", self.port, self.baud)
    }
}

/// The connector a `kind = "tcp"` or `"serial"` link describes (built from the config in
/// `robot/any.rs`).
#[derive(Debug, Clone)]
pub enum LinkConnector {
    Tcp(TcpConnector),
    Serial(SerialConnector),
}

/// Either stream a [`LinkConnector`] opens.
#[derive(Debug)]
pub enum LinkStream {
    Tcp(TcpStream),
    Serial(SerialStream),
}

impl Connector for LinkConnector {
    type Stream = LinkStream;

    async fn connect(&mut self) -> io::Result<LinkStream> {
        match self {
            LinkConnector::Tcp(c) => c.connect().await.map(LinkStream::Tcp),
            LinkConnector::Serial(c) => c.connect().await.map(LinkStream::Serial),
        }
    }

    fn endpoint(&self) -> String {
        match self {
            LinkConnector::Tcp(c) => c.endpoint(),
            LinkConnector::Serial(c) => c.endpoint(),
        }
    }
}

impl AsyncRead for LinkStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        match self.get_mut() {
            LinkStream::Tcp(s) => Pin::new(s).poll_read(cx, buf),
            LinkStream::Serial(s) => Pin::new(s).poll_read(cx, buf),
        }
    }
}

impl AsyncWrite for LinkStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        match self.get_mut() {
            LinkStream::Tcp(s) => Pin::new(s).poll_write(cx, buf),
            LinkStream::Serial(s) => Pin::new(s).poll_write(cx, buf),
        }
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match self.get_mut() {
            LinkStream::Tcp(s) => Pin::new(s).poll_flush(cx),
            LinkStream::Serial(s) => Pin::new(s).poll_flush(cx),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match self.get_mut() {
            LinkStream::Tcp(s) => Pin::new(s).poll_shutdown(cx),
            LinkStream::Serial(s) => Pin::new(s).poll_shutdown(cx),
        }
    }
}

/// A connector made from a closure: for in-memory links (`tokio::io::duplex`) and for tests
/// that count or script connection attempts.
pub struct FnConnector<F> {
    make: F,
    endpoint: String,
}

impl<F> FnConnector<F> {
    pub fn new(endpoint: impl Into<String>, make: F) -> Self {
        FnConnector {
            make,
            endpoint: endpoint.into(),
        }
    }
}

impl<F, Fut, S> Connector for FnConnector<F>
where
    F: FnMut() -> Fut + Send,
    Fut: Future<Output = io::Result<S>> + Send,
    S: AsyncRead + AsyncWrite + Unpin + Send,
{
    type Stream = S;

    fn connect(&mut self) -> impl Future<Output = io::Result<S>> + Send {
        (self.make)()
    }

    fn endpoint(&self) -> String {
        self.endpoint.clone()
    }
}
