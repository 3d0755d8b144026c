//! The operator token: loaded from a file only the service can read, compared in constant time.
//!
//! The token is what separates "may watch" from "may move the robot" once the port is reachable
//! from beyond the machine, so the file holding it must not be readable by anyone else (the
//! daemon refuses to start otherwise) and a wrong guess must not reveal, through timing, how
//! many of its bytes were right.

use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Shorter tokens are refused: 16 random characters is the least worth calling a secret.
pub const MIN_TOKEN_BYTES: usize = 16;
/// Longer files are refused before reading them whole.
pub const MAX_TOKEN_BYTES: usize = 1024;

/// A secret shared by the daemon and its operators. `Debug` never shows it.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("token file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("token file {path} is not a regular file")]
    NotAFile { path: PathBuf },
    #[error(
        "token file {path} has mode {mode:04o}: it must not be accessible to group or others (chmod 600)"
    )]
    Permissions { path: PathBuf, mode: u32 },
    #[error("token file {path} is larger than {MAX_TOKEN_BYTES} bytes")]
    TooLarge { path: PathBuf },
    #[error("token{}: {problem}", at_path(.path))]
    Invalid {
        path: Option<PathBuf>,
        problem: TokenProblem,
    },
}

fn at_path(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map(|p| format!(" in {}", p.display()))
        .unwrap_or_default()
}

/// What is wrong with a token's text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TokenProblem {
    #[error("it is empty")]
    Empty,
    #[error("it has {len} characters, at least {MIN_TOKEN_BYTES} are needed")]
    TooShort { len: usize },
    #[error("it has {len} characters, at most {MAX_TOKEN_BYTES} are allowed")]
    TooLong { len: usize },
    #[error("byte {offset} is not a printable ASCII character (allowed: '!' to '~')")]
    BadCharacter { offset: usize },
}

impl Token {
    /// A token from its text. Printable ASCII without spaces only, so it survives a JSON
    /// string, a shell variable and a file edited by hand alike.
    pub fn new(text: &str) -> Result<Token, TokenProblem> {
        if text.is_empty() {
            return Err(TokenProblem::Empty);
        }
        if let Some(offset) = text.bytes().position(|b| !(b'!'..=b'~').contains(&b)) {
            return Err(TokenProblem::BadCharacter { offset });
        }
        if text.len() < MIN_TOKEN_BYTES {
            return Err(TokenProblem::TooShort { len: text.len() });
        }
        if text.len() > MAX_TOKEN_BYTES {
            return Err(TokenProblem::TooLong { len: text.len() });
        }
        Ok(Token(text.to_owned()))
    }

    /// Loads the token from `path`: refuses a file that group or others can access, then takes
    /// its content without surrounding whitespace (a trailing newline is normal).
    pub fn load_file(path: &Path) -> Result<Token, TokenError> {
        let io_error = |source| TokenError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io_error)?;
        let meta = file.metadata().map_err(io_error)?;
        if !meta.is_file() {
            return Err(TokenError::NotAFile {
                path: path.to_path_buf(),
            });
        }
        check_private(path, &meta)?;
        let mut raw = Vec::new();
        file.take(MAX_TOKEN_BYTES as u64 + 64)
            .read_to_end(&mut raw)
            .map_err(io_error)?;
        if raw.len() > MAX_TOKEN_BYTES + 63 {
            return Err(TokenError::TooLarge {
                path: path.to_path_buf(),
            });
        }
        let invalid = |problem| TokenError::Invalid {
            path: Some(path.to_path_buf()),
            problem,
        };
        let text = match std::str::from_utf8(&raw) {
            Ok(text) => text,
            Err(e) => {
                return Err(invalid(TokenProblem::BadCharacter {
                    offset: e.valid_up_to(),
                }))
            }
        };
        Token::new(text.trim()).map_err(invalid)
    }

    /// Whether `presented` is this token, in time that depends only on the lengths.
    pub fn matches(&self, presented: &str) -> bool {
        constant_time_eq(self.0.as_bytes(), presented.as_bytes())
    }

    /// The text, for the client that sends it. Never log it.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Token(<{} bytes, redacted>)", self.0.len())
    }
}

#[cfg(unix)]
fn check_private(path: &Path, meta: &std::fs::Metadata) -> Result<(), TokenError> {
    use std::os::unix::fs::PermissionsExt;
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(TokenError::Permissions {
            path: path.to_path_buf(),
            mode,
        });
    }
    Ok(())
}

#[cfg(not(unix))]
fn check_private(_path: &Path, _meta: &std::fs::Metadata) -> Result<(), TokenError> {
    Ok(())
}

/// Equality whose running time does not depend on where the inputs differ.
///
/// Unequal lengths return early: that reveals the token's length, which is acceptable (it is
/// documented, and at 16+ random characters the length is no help to a guesser). For equal
/// lengths every byte pair is XORed and OR-folded, with no branch on the data; `black_box`
/// keeps the optimiser from turning the fold back into an early exit.
pub fn constant_time_eq(expected: &[u8], presented: &[u8]) -> bool {
    if expected.len() != presented.len() {
        return false;
    }
    let mut diff = 0u8;
    for (a, b) in expected.iter().zip(presented) {
        diff |= std::hint::black_box(a ^ b);
    }
    std::hint::black_box(diff) == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn write_token_file(dir: &Path, content: &[u8], mode: u32) -> PathBuf {
        let path = dir.join("operator.token");
        let mut file = std::fs::File::create(&path).expect("create");
        file.write_all(content).expect("write");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
        }
        path
    }

    #[test]
    fn compare_is_exact() {
        assert!(constant_time_eq(b"abcdef", b"abcdef"));
        assert!(!constant_time_eq(b"abcdef", b"abcdeg"));
        assert!(!constant_time_eq(b"abcdef", b"bbcdef"));
        assert!(!constant_time_eq(b"abcdef", b"abcde"));
        assert!(!constant_time_eq(b"", b"a"));
        assert!(constant_time_eq(b"", b""));
    }

    #[test]
    fn loads_a_private_file_and_trims_the_newline() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = write_token_file(dir.path(), b"0123456789abcdef0123\n", 0o600);
        let token = Token::load_file(&path).expect("valid token file");
        assert!(token.matches("0123456789abcdef0123"));
        assert!(!token.matches("0123456789abcdef0124"));
        assert!(!format!("{token:?}").contains("0123"));
    }

    #[cfg(unix)]
    #[test]
    fn refuses_a_file_others_can_read() {
        let dir = tempfile::tempdir().expect("tempdir");
        for mode in [0o640, 0o604, 0o660, 0o644] {
            let path = write_token_file(dir.path(), b"0123456789abcdef0123\n", mode);
            let err = Token::load_file(&path).expect_err("shared file");
            assert!(
                matches!(err, TokenError::Permissions { mode: m, .. } if m == mode),
                "{err}"
            );
        }
    }

    #[test]
    fn refuses_empty_short_and_odd_tokens() {
        let dir = tempfile::tempdir().expect("tempdir");
        let cases: [(&[u8], TokenProblem); 4] = [
            (b"  \n", TokenProblem::Empty),
            (b"short\n", TokenProblem::TooShort { len: 5 }),
            (
                b"0123456789 abcdef",
                TokenProblem::BadCharacter { offset: 10 },
            ),
            (
                b"0123456789abcdef\xff",
                TokenProblem::BadCharacter { offset: 16 },
            ),
        ];
        for (content, expected) in cases {
            let path = write_token_file(dir.path(), content, 0o600);
            match Token::load_file(&path) {
                Err(TokenError::Invalid { problem, .. }) => assert_eq!(problem, expected),
                other => panic!("{content:?}: expected {expected:?}, got {other:?}"),
            }
        }
        let big = vec![b'a'; MAX_TOKEN_BYTES + 100];
        let path = write_token_file(dir.path(), &big, 0o600);
        assert!(matches!(
            Token::load_file(&path),
            Err(TokenError::TooLarge { .. })
        ));
    }

    #[test]
    fn a_missing_file_names_the_path() {
        let err = Token::load_file(Path::new("/nonexistent/scpcal.token")).expect_err("missing");
        assert!(
            err.to_string().contains("/nonexistent/scpcal.token"),
            "{err}"
        );
    }
}
