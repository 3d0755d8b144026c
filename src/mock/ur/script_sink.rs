//! The secondary interface: reads programs, runs each once complete, answers nothing.

use super::script::{take_program, MAX_PROGRAM_LEN};
use super::MockUr;
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;

/// Serves one connection until EOF, an error, an over-long program or a drop signal.
pub(super) async fn serve_script_link(ur: MockUr, mut stream: TcpStream) {
    let mut drop_signal = ur.robot.drop_signal();
    drop_signal.mark_unchanged();
    let mut buffer: Vec<u8> = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        let read = tokio::select! {
            _ = drop_signal.changed() => return,
            read = stream.read(&mut chunk) => read,
        };
        match read {
            Ok(0) | Err(_) => {
                if !buffer.is_empty() {
                    tracing::info!(
                        bytes = buffer.len(),
                        "mock UR: incomplete program dropped (no final newline)"
                    );
                }
                return;
            }
            Ok(n) => buffer.extend_from_slice(&chunk[..n]),
        }
        while let Some((program, used)) = take_program(&buffer) {
            buffer.drain(..used);
            ur.run_program(&program);
        }
        if buffer.len() > MAX_PROGRAM_LEN {
            let mut side = ur.lock();
            side.counters.programs_refused += 1;
            side.counters.last_refusal = Some("program too long".into());
            return;
        }
    }
}
