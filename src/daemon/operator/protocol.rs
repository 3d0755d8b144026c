//! The operator wire format (`protocol/operator.md`): requests, replies and stream lines, and
//! the parser that turns any byte string into either a request or an error that names the
//! problem.
//!
//! The parser works on a `serde_json::Value` first and only then on [`Command`], so that `id`
//! and `token` are taken out (and `id` echoed) before the command's own fields are checked,
//! and so that each kind of mistake gets its own error code instead of one serde message.

use crate::daemon::api::{Command, EngineError, Event, Status};
use crate::daemon::job::StatusWithJob;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// Every `cmd` the server knows, in the order `protocol/operator.md` lists them.
pub const COMMAND_NAMES: [&str; 16] = [
    "status",
    "start",
    "continue",
    "abort",
    "stop",
    "resume",
    "result",
    "accept",
    "reject",
    "history",
    "rollback",
    "teach",
    "verify",
    "check",
    "unattended",
    SUBSCRIBE,
];

/// The one request that is not an engine command: it turns the connection into an event stream.
pub const SUBSCRIBE: &str = "subscribe";

/// Why a request failed, as the `code` of an error reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The line is not UTF-8.
    InvalidUtf8,
    /// The line is not JSON.
    BadJson,
    /// JSON, but not a valid request: not an object, a missing or mistyped field, an unknown field.
    BadRequest,
    /// `cmd` names no command.
    UnknownCommand,
    /// The command needs the token and it is missing or wrong.
    Unauthorized,
    /// The line exceeded the size cap; the server closes the connection.
    TooLong,
    /// The connection limit is reached; the server closes the connection.
    Busy,
    /// No complete line within the idle timeout; the server closes the connection.
    IdleTimeout,
    /// Too many bad requests on one connection; the server closes it.
    TooManyErrors,
    /// The engine did not answer in time. The command may still take effect: check `status`.
    EngineTimeout,
    /// The server is shutting down; the connection closes.
    ShuttingDown,
    /// From the engine: the command does not fit the campaign's phase.
    WrongPhase,
    /// From the engine: no such campaign, calibration or placement.
    NotFound,
    /// From the engine: a device failed.
    Device,
    /// From the engine: persisting failed.
    Storage,
    /// From the engine: the command's arguments are not acceptable.
    Invalid,
    /// The server failed to encode its reply (a bug; the reply says what).
    Internal,
    /// A code this client does not know (a newer server).
    #[serde(other)]
    Unknown,
}

impl ErrorCode {
    /// Errors after which the server closes the connection.
    pub fn closes_connection(self) -> bool {
        matches!(
            self,
            ErrorCode::TooLong
                | ErrorCode::Busy
                | ErrorCode::IdleTimeout
                | ErrorCode::TooManyErrors
                | ErrorCode::ShuttingDown
        )
    }
}

/// The `error` member of a failed reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireError {
    pub code: ErrorCode,
    pub message: String,
}

impl WireError {
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        WireError {
            code,
            message: message.into(),
        }
    }
}

impl From<&EngineError> for WireError {
    fn from(error: &EngineError) -> Self {
        let (code, message) = match error {
            EngineError::WrongPhase(m) => (ErrorCode::WrongPhase, m.clone()),
            EngineError::NotFound(m) => (ErrorCode::NotFound, m.clone()),
            EngineError::Device(m) => (ErrorCode::Device, m.clone()),
            EngineError::Storage(m) => (ErrorCode::Storage, m.clone()),
            EngineError::Invalid(m) => (ErrorCode::Invalid, m.clone()),
            EngineError::ShuttingDown => (ErrorCode::ShuttingDown, error.to_string()),
        };
        WireError { code, message }
    }
}

/// One reply line: `{"id":..,"ok":true,"result":..}` or `{"id":..,"ok":false,"error":..}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The request's `id`, echoed; absent when the request had none or could not be read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<Value>,
    pub ok: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result: Option<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<WireError>,
}

impl Reply {
    pub fn success(id: Option<Value>, result: Value) -> Self {
        Reply {
            id,
            ok: true,
            result: Some(result),
            error: None,
        }
    }

    pub fn failure(id: Option<Value>, error: WireError) -> Self {
        Reply {
            id,
            ok: false,
            result: None,
            error: Some(error),
        }
    }

    /// The result, or the error (a reply claiming failure without an error is a protocol
    /// violation, reported as such).
    pub fn into_result(self) -> Result<Value, WireError> {
        match (self.ok, self.error) {
            (true, _) => Ok(self.result.unwrap_or(Value::Null)),
            (false, Some(error)) => Err(error),
            (false, None) => Err(WireError::new(
                ErrorCode::Unknown,
                "the server reported a failure without an error",
            )),
        }
    }

    /// The reply as one line, `\n` included.
    pub fn to_line(&self) -> Vec<u8> {
        encode_line(self)
    }
}

/// One line of a subscription: an engine [`Event`], or one of the server's own lines.
/// All carry an `event` member naming their kind.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamLine {
    /// `{"event":"status","status":{..}}`: the engine's status, first on subscribing and
    /// again whenever it changes.
    Status(Box<Status>),
    /// `{"event":"lagged","missed":N}`: this subscriber fell behind and lost N events.
    Lagged { missed: u64 },
    /// `{"event":"shutdown"}`: the server is closing the stream.
    Shutdown,
    /// An engine event, as [`Event`] serializes it.
    Engine(Event),
}

/// The `status` stream line as sent: the status with its derived `job` (read back by
/// [`ServerLine::Status`], which takes the status members and leaves `job`).
#[derive(Serialize)]
struct StatusLine<'a> {
    event: &'static str,
    status: StatusWithJob<'a>,
}

/// The server's own stream lines, in the same `event`-tagged shape as [`Event`].
#[derive(Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
enum ServerLine {
    Status { status: Box<Status> },
    Lagged { missed: u64 },
    Shutdown,
}

impl StreamLine {
    /// The line, `\n` included.
    pub fn to_line(&self) -> Vec<u8> {
        match self {
            StreamLine::Status(status) => encode_line(&StatusLine {
                event: "status",
                status: StatusWithJob::new(status),
            }),
            StreamLine::Lagged { missed } => encode_line(&ServerLine::Lagged { missed: *missed }),
            StreamLine::Shutdown => encode_line(&ServerLine::Shutdown),
            StreamLine::Engine(event) => encode_line(event),
        }
    }

    /// Parses a line the server sent.
    pub fn parse(line: &[u8]) -> Result<StreamLine, serde_json::Error> {
        let value: Value = serde_json::from_slice(line)?;
        let kind = value.get("event").and_then(Value::as_str);
        if matches!(kind, Some("status" | "lagged" | "shutdown")) {
            Ok(match serde_json::from_value(value)? {
                ServerLine::Status { status } => StreamLine::Status(status),
                ServerLine::Lagged { missed } => StreamLine::Lagged { missed },
                ServerLine::Shutdown => StreamLine::Shutdown,
            })
        } else {
            serde_json::from_value(value).map(StreamLine::Engine)
        }
    }
}

/// A request read from the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The client's `id` (a number or a string), echoed in the reply.
    pub id: Option<Value>,
    /// The operator token, when the client sent one.
    pub token: Option<String>,
    pub body: RequestBody,
}

#[derive(Debug, Clone, PartialEq)]
pub enum RequestBody {
    /// Turn this connection into an event stream.
    Subscribe,
    /// Hand a command to the engine.
    Command(Command),
}

impl RequestBody {
    pub fn name(&self) -> &'static str {
        match self {
            RequestBody::Subscribe => SUBSCRIBE,
            RequestBody::Command(command) => command.name(),
        }
    }
}

/// A request that could not be read, with the `id` to echo when one could be found.
#[derive(Debug, Clone, PartialEq)]
pub struct RequestError {
    pub id: Option<Value>,
    pub error: WireError,
}

impl RequestError {
    fn new(id: Option<Value>, code: ErrorCode, message: impl Into<String>) -> Self {
        RequestError {
            id,
            error: WireError::new(code, message),
        }
    }

    pub fn into_reply(self) -> Reply {
        Reply::failure(self.id, self.error)
    }
}

impl Request {
    /// The request as one line, `\n` included (what the client sends).
    pub fn to_line(&self) -> Vec<u8> {
        let mut object = match &self.body {
            RequestBody::Subscribe => {
                let mut map = Map::new();
                map.insert("cmd".into(), Value::from(SUBSCRIBE));
                map
            }
            RequestBody::Command(command) => match serde_json::to_value(command) {
                Ok(Value::Object(map)) => map,
                // `Command` is an internally tagged enum: it always serializes to an object.
                _ => Map::new(),
            },
        };
        if let Some(id) = &self.id {
            object.insert("id".into(), id.clone());
        }
        if let Some(token) = &self.token {
            object.insert("token".into(), Value::from(token.as_str()));
        }
        encode_line(&Value::Object(object))
    }
}

/// Reads one request line (without its `\n`). Never panics, whatever the bytes.
pub fn parse_request(line: &[u8]) -> Result<Request, RequestError> {
    let text = std::str::from_utf8(line).map_err(|e| {
        RequestError::new(
            None,
            ErrorCode::InvalidUtf8,
            format!(
                "the request is not valid UTF-8 (bad byte at offset {})",
                e.valid_up_to()
            ),
        )
    })?;
    let value: Value = serde_json::from_str(text).map_err(|e| {
        RequestError::new(
            None,
            ErrorCode::BadJson,
            format!("the request is not JSON: {e}"),
        )
    })?;
    let Value::Object(mut object) = value else {
        return Err(RequestError::new(
            None,
            ErrorCode::BadRequest,
            format!("a request must be a JSON object, not {}", json_kind(&value)),
        ));
    };
    let id = match object.remove("id") {
        None | Some(Value::Null) => None,
        Some(id @ (Value::Number(_) | Value::String(_))) => Some(id),
        Some(other) => {
            return Err(RequestError::new(
                None,
                ErrorCode::BadRequest,
                format!(
                    "`id` must be a number or a string, not {}",
                    json_kind(&other)
                ),
            ))
        }
    };
    let bad = |code, message: String| RequestError::new(id.clone(), code, message);
    let token = match object.remove("token") {
        None => None,
        Some(Value::String(token)) => Some(token),
        Some(other) => {
            return Err(bad(
                ErrorCode::BadRequest,
                format!("`token` must be a string, not {}", json_kind(&other)),
            ))
        }
    };
    let name = match object.get("cmd") {
        None => return Err(bad(ErrorCode::BadRequest, "missing field `cmd`".to_owned())),
        Some(Value::String(name)) => name.clone(),
        Some(other) => {
            return Err(bad(
                ErrorCode::BadRequest,
                format!("`cmd` must be a string, not {}", json_kind(other)),
            ))
        }
    };
    if !COMMAND_NAMES.contains(&name.as_str()) {
        return Err(bad(
            ErrorCode::UnknownCommand,
            format!(
                "unknown command `{}`; the commands are: {}",
                clip(&name, 64),
                COMMAND_NAMES.join(", ")
            ),
        ));
    }
    let body = if name == SUBSCRIBE {
        if let Some(field) = object.keys().find(|k| *k != "cmd") {
            return Err(bad(
                ErrorCode::BadRequest,
                format!("subscribe: unknown field `{}`", clip(field, 64)),
            ));
        }
        RequestBody::Subscribe
    } else {
        RequestBody::Command(
            parse_command(&name, object).map_err(|m| bad(ErrorCode::BadRequest, m))?,
        )
    };
    Ok(Request { id, token, body })
}

/// The command's own fields, checked by `Command`'s serde form. Unknown fields are checked
/// here as well: an internally tagged enum does not reject them on its unit variants.
fn parse_command(name: &str, object: Map<String, Value>) -> Result<Command, String> {
    let given: Vec<String> = object.keys().cloned().collect();
    let command: Command =
        // serde quotes unknown field names whole: clipped like every echo of client text.
        serde_json::from_value(Value::Object(object))
            .map_err(|e| format!("{name}: {}", clip(&e.to_string(), 200)))?;
    let known = match serde_json::to_value(&command) {
        Ok(Value::Object(map)) => map,
        _ => Map::new(),
    };
    if let Some(field) = given.iter().find(|k| !known.contains_key(*k)) {
        return Err(format!("{name}: unknown field `{}`", clip(field, 64)));
    }
    Ok(command)
}

fn json_kind(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// At most `max` characters of a client's text, for error messages.
fn clip(text: &str, max: usize) -> String {
    match text.char_indices().nth(max) {
        Some((end, _)) => format!("{}...", &text[..end]),
        None => text.to_owned(),
    }
}

/// Serializes one line. Our wire types only hold strings, numbers and `Value`s, which always
/// serialize; should that ever fail, the peer gets an `internal` error line rather than nothing.
fn encode_line<T: Serialize>(value: &T) -> Vec<u8> {
    let mut line = serde_json::to_vec(value).unwrap_or_else(|e| {
        let fallback = Reply::failure(
            None,
            WireError::new(ErrorCode::Internal, format!("encoding the reply: {e}")),
        );
        serde_json::to_vec(&fallback).unwrap_or_default()
    });
    line.push(b'\n');
    line
}

#[cfg(test)]
mod tests;
