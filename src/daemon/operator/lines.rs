//! Newline framing with a hard cap, shared by the server and the client.
//!
//! Neither `BufRead::read_line` nor an uncapped codec may be pointed at a socket: a peer that
//! never sends `\n` would grow the buffer without bound. This reader never holds more than the
//! cap plus one read chunk, and it hands back raw bytes so that invalid UTF-8 is a reply (the
//! caller's decision) rather than a dead stream, which is what `tokio_util`'s `LinesCodec` does
//! after its first decoding error.

use bytes::{Bytes, BytesMut};
use std::io;
use tokio::io::{AsyncRead, AsyncReadExt};

/// The largest single read; keeps the buffer close to the cap even for a huge cap.
const READ_CHUNK: usize = 8 * 1024;

/// One result of [`LineReader::next_line`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Line {
    /// A line without its `\n` (and without one `\r` before it). The last line of a stream may
    /// end at end-of-file instead of `\n`.
    Complete(Bytes),
    /// The line grew past the cap. The reader is left mid-line and should be dropped.
    TooLong,
    /// The peer closed its side and nothing is left.
    Eof,
}

/// Reads capped lines from `R`.
///
/// `next_line` is cancel-safe: everything read so far lives in `self`, so it can sit in a
/// `select!` next to a timeout or a shutdown signal without losing bytes.
#[derive(Debug)]
pub struct LineReader<R> {
    inner: R,
    buf: BytesMut,
    max_line_bytes: usize,
    /// How much of `buf` is known to hold no `\n`, so a slow sender is not rescanned per byte.
    scanned: usize,
}

impl<R: AsyncRead + Unpin> LineReader<R> {
    pub fn new(inner: R, max_line_bytes: usize) -> Self {
        LineReader {
            inner,
            buf: BytesMut::new(),
            max_line_bytes,
            scanned: 0,
        }
    }

    /// The next line, `TooLong` once the current line exceeds the cap, or `Eof`.
    pub async fn next_line(&mut self) -> io::Result<Line> {
        loop {
            if let Some(line) = self.take_line() {
                return Ok(line);
            }
            // One byte of slack for a `\r` that will be stripped.
            let limit = self.max_line_bytes.saturating_add(1);
            if self.buf.len() > limit {
                return Ok(Line::TooLong);
            }
            let room = limit
                .saturating_add(1)
                .saturating_sub(self.buf.len())
                .clamp(1, READ_CHUNK);
            self.buf.reserve(room);
            let read = (&mut self.inner)
                .take(room as u64)
                .read_buf(&mut self.buf)
                .await?;
            if read == 0 {
                return Ok(self.finish());
            }
        }
    }

    /// The raw reader, for a connection that stops reading lines (a subscription drains it).
    pub fn get_mut(&mut self) -> &mut R {
        &mut self.inner
    }

    fn take_line(&mut self) -> Option<Line> {
        let offset = self.buf[self.scanned..].iter().position(|&b| b == b'\n');
        let Some(offset) = offset else {
            self.scanned = self.buf.len();
            return None;
        };
        let newline = self.scanned + offset;
        let mut line = self.buf.split_to(newline + 1);
        self.scanned = 0;
        line.truncate(newline);
        Some(self.checked(line))
    }

    /// End of file: a last line without `\n` still counts.
    fn finish(&mut self) -> Line {
        if self.buf.is_empty() {
            return Line::Eof;
        }
        let line = self.buf.split();
        self.scanned = 0;
        self.checked(line)
    }

    fn checked(&self, mut line: BytesMut) -> Line {
        if line.last() == Some(&b'\r') {
            line.truncate(line.len() - 1);
        }
        if line.len() > self.max_line_bytes {
            Line::TooLong
        } else {
            Line::Complete(line.freeze())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::pin::Pin;
    use std::task::{Context, Poll};
    use tokio::io::ReadBuf;

    /// Serves `data` in chunks of the given sizes (cycled), like a socket would.
    struct Chunked {
        data: Vec<u8>,
        at: usize,
        sizes: Vec<usize>,
        turn: usize,
    }

    impl AsyncRead for Chunked {
        fn poll_read(
            mut self: Pin<&mut Self>,
            _cx: &mut Context<'_>,
            buf: &mut ReadBuf<'_>,
        ) -> Poll<io::Result<()>> {
            let size = self.sizes[self.turn % self.sizes.len()].max(1);
            self.turn += 1;
            let end = (self.at + size)
                .min(self.data.len())
                .min(self.at + buf.remaining());
            let start = self.at;
            buf.put_slice(&self.data[start..end]);
            self.at = end;
            Poll::Ready(Ok(()))
        }
    }

    fn read_all(data: &[u8], sizes: Vec<usize>, max: usize) -> Vec<Line> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("runtime");
        rt.block_on(async {
            let source = Chunked {
                data: data.to_vec(),
                at: 0,
                sizes,
                turn: 0,
            };
            let mut reader = LineReader::new(source, max);
            let mut out = Vec::new();
            loop {
                let line = reader.next_line().await.expect("in-memory read");
                let stop = line != Line::Eof && !matches!(line, Line::Complete(_));
                let eof = line == Line::Eof;
                out.push(line);
                if stop || eof {
                    return out;
                }
            }
        })
    }

    fn complete(s: &str) -> Line {
        Line::Complete(Bytes::copy_from_slice(s.as_bytes()))
    }

    #[test]
    fn splits_lines_strips_cr_and_keeps_a_last_line_without_newline() {
        let lines = read_all(b"a\r\nbc\n\nlast", vec![1], 16);
        assert_eq!(
            lines,
            vec![
                complete("a"),
                complete("bc"),
                complete(""),
                complete("last"),
                Line::Eof
            ]
        );
    }

    #[test]
    fn a_line_at_the_cap_passes_and_one_byte_more_does_not() {
        let lines = read_all(b"12345\n123456\n", vec![3], 5);
        assert_eq!(lines, vec![complete("12345"), Line::TooLong]);
        // Also when the oversized line never ends.
        let endless = vec![b'x'; 100];
        assert_eq!(read_all(&endless, vec![7], 5), vec![Line::TooLong]);
    }

    #[test]
    fn a_cr_before_the_newline_does_not_count_against_the_cap() {
        assert_eq!(
            read_all(b"12345\r\n", vec![100], 5),
            vec![complete("12345"), Line::Eof]
        );
    }

    proptest! {
        #[test]
        fn lines_match_a_plain_split_for_any_chunking(
            data in proptest::collection::vec(prop_oneof![Just(b'\n'), Just(b'a'), any::<u8>()], 0..300),
            sizes in proptest::collection::vec(1usize..40, 1..5),
        ) {
            let max = 1000;
            let got = read_all(&data, sizes, max);
            let mut expected: Vec<Line> = Vec::new();
            let mut pieces: Vec<&[u8]> = data.split(|&b| b == b'\n').collect();
            if pieces.last().is_some_and(|p| p.is_empty()) {
                pieces.pop();
            }
            for piece in pieces {
                let piece = piece.strip_suffix(b"\r").unwrap_or(piece);
                expected.push(Line::Complete(Bytes::copy_from_slice(piece)));
            }
            expected.push(Line::Eof);
            prop_assert_eq!(got, expected);
        }
    }
}
