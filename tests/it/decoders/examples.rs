//! The documented examples of each decoder's input: the seeds of every mutation.

use super::*;

/// Both directions of the robot transcript, each line with its LF, and the whole
/// transcript as one stream.
pub fn robot() -> Vec<Vec<u8>> {
    let doc = read_doc("protocol/robot.md");
    let mut lines: Vec<Vec<u8>> = ["> ", "< "]
        .iter()
        .flat_map(|d| transcript(&doc, d))
        .map(|mut l| {
            l.push(b'\n');
            l
        })
        .collect();
    assert!(lines.len() >= 28, "robot transcript: {} lines", lines.len());
    lines.push(lines.concat());
    lines
}

/// The hex examples of `protocol/sensor.md`, each a frame, and all of them as one stream.
pub fn sensor() -> Vec<Vec<u8>> {
    let doc = read_doc("protocol/sensor.md");
    let mut frames: Vec<Vec<u8>> = fenced(&doc, "hex example=")
        .iter()
        .map(|block| {
            block
                .split_whitespace()
                .map(|h| u8::from_str_radix(h, 16).expect("hex byte"))
                .collect()
        })
        .collect();
    assert_eq!(frames.len(), 6, "sensor examples");
    frames.push(frames.concat());
    frames
}

/// The client lines of the operator transcripts.
pub fn operator() -> Vec<Vec<u8>> {
    let lines = transcript(&read_doc("protocol/operator.md"), "> ");
    assert!(
        lines.len() >= 15,
        "operator transcript: {} lines",
        lines.len()
    );
    lines
}

/// The daemon's lines of the operator transcripts (replies and subscription lines), each
/// behind the byte that picks the command it answers (`checks::reply_commands`): the
/// command of the request line before it, or `status` for stream lines.
pub fn operator_reply() -> Vec<Vec<u8>> {
    let commands = checks::reply_commands();
    let mut out = Vec::new();
    for block in fenced(&read_doc("protocol/operator.md"), "transcript") {
        let mut pick = 0u8;
        for line in block.lines() {
            if let Some(request) = line.strip_prefix("> ") {
                let name = serde_json::from_str::<serde_json::Value>(request)
                    .ok()
                    .and_then(|v| v.get("cmd").and_then(|c| c.as_str()).map(str::to_owned));
                pick = commands
                    .iter()
                    .position(|c| Some(c.name()) == name.as_deref())
                    .map_or(0, |i| i as u8);
            } else if let Some(reply) = line.strip_prefix("< ") {
                let mut input = vec![pick];
                input.extend_from_slice(reply.as_bytes());
                out.push(input);
            }
        }
    }
    assert!(out.len() >= 15, "operator replies: {} lines", out.len());
    out
}

pub fn dataset() -> Vec<Vec<u8>> {
    let blocks = fenced(&read_doc("protocol/dataset.md"), "json");
    assert_eq!(blocks.len(), 1, "dataset example");
    blocks.into_iter().map(String::into_bytes).collect()
}

/// The hex examples of `protocol/simple-message.md`, each behind the format byte the
/// check reads first, and all little-endian ones as one stream.
pub fn simple_message() -> Vec<Vec<u8>> {
    let doc = read_doc("protocol/simple-message.md");
    let mut out = Vec::new();
    let mut stream = vec![0u8];
    for block in fenced(&doc, "hex") {
        let mut lines = block.lines();
        let title = lines.next().unwrap_or_default();
        let big = title.ends_with(": big");
        let hex: String = lines.flat_map(|l| l.split_whitespace()).collect();
        let bytes: Vec<u8> = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex"))
            .collect();
        if !big {
            stream.extend_from_slice(&bytes);
        }
        let mut e = vec![u8::from(big)];
        e.extend(bytes);
        out.push(e);
    }
    out.push(stream);
    out
}

pub fn config() -> Vec<Vec<u8>> {
    vec![
        read_doc("config/scpcal.toml").into_bytes(),
        read_doc("config/reference.toml").into_bytes(),
    ]
}
