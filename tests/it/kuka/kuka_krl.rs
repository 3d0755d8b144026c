//! The shipped KRL (`deploy/kuka/`) against itself, its EthernetKRL channel and the Rust
//! client: blocks balanced, every EKI tag the program uses declared in `ScpCal.xml`, the
//! channel's tags exactly the client's list (`scpcal::devices::robot::kuka::eki`), the
//! KUKAVARPROXY globals exactly the client's list (`...::kuka::vars`), both ways.

use scpcal::devices::robot::kuka::eki::{self, EkiCommand};
use scpcal::devices::robot::kuka::vars;
use scpcal::devices::robot::kuka::xml::{parse_document, Element, Parsed};
use std::collections::BTreeSet;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn read(path: &str) -> String {
    std::fs::read_to_string(Path::new(ROOT).join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The code of a KRL line: without its `;` comment, trimmed.
fn code(line: &str) -> &str {
    let mut in_string = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => in_string = !in_string,
            ';' if !in_string => return line[..i].trim(),
            _ => {}
        }
    }
    line.trim()
}

/// Checks DEF/END, DEFFCT/ENDFCT, DEFDAT/ENDDAT, IF/ENDIF, LOOP/ENDLOOP, WHILE/ENDWHILE,
/// FOR/ENDFOR, SWITCH/ENDSWITCH, REPEAT/UNTIL and ;FOLD/;ENDFOLD; ELSE only in an IF, CASE
/// and DEFAULT only in a SWITCH, an IF always with THEN, nothing outside a DEF but headers.
fn check_blocks(file: &str, text: &str) -> Vec<String> {
    let mut stack: Vec<(&'static str, usize)> = Vec::new();
    let mut folds = 0i32;
    let mut errors = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let comment = raw.trim().to_ascii_uppercase();
        if comment.starts_with(";FOLD") {
            folds += 1;
        } else if comment.starts_with(";ENDFOLD") {
            folds -= 1;
            if folds < 0 {
                errors.push(format!("{file}:{line}: ;ENDFOLD without ;FOLD"));
            }
        }
        let code = code(raw).to_ascii_uppercase();
        if code.is_empty() {
            continue;
        }
        let first = code.split_whitespace().next().unwrap_or("");
        let first = first.split('(').next().unwrap_or(first);
        if stack.is_empty() && !["DEF", "DEFFCT", "DEFDAT", "&ACCESS", "&REL"].contains(&first) {
            errors.push(format!("{file}:{line}: `{code}` outside any DEF"));
        }
        let opens = match first {
            "DEF" => Some("DEF"),
            "DEFFCT" => Some("DEFFCT"),
            "DEFDAT" => Some("DEFDAT"),
            "LOOP" => Some("LOOP"),
            "WHILE" => Some("WHILE"),
            "FOR" => Some("FOR"),
            "SWITCH" => Some("SWITCH"),
            "REPEAT" => Some("REPEAT"),
            "IF" => {
                if !code.ends_with("THEN") {
                    errors.push(format!("{file}:{line}: IF without THEN at the end"));
                }
                Some("IF")
            }
            _ => None,
        };
        let closes = match first {
            "END" => Some("DEF"),
            "ENDFCT" => Some("DEFFCT"),
            "ENDDAT" => Some("DEFDAT"),
            "ENDIF" => Some("IF"),
            "ENDLOOP" => Some("LOOP"),
            "ENDWHILE" => Some("WHILE"),
            "ENDFOR" => Some("FOR"),
            "ENDSWITCH" => Some("SWITCH"),
            "UNTIL" => Some("REPEAT"),
            _ => None,
        };
        if let Some(kind) = opens {
            stack.push((kind, line));
        } else if let Some(kind) = closes {
            match stack.pop() {
                Some((open, _)) if open == kind => {}
                Some((open, at)) => {
                    errors.push(format!("{file}:{line}: {first} closes {open} of line {at}"))
                }
                None => errors.push(format!("{file}:{line}: {first} closes nothing")),
            }
        } else if first == "ELSE" && stack.last().map(|s| s.0) != Some("IF") {
            errors.push(format!("{file}:{line}: ELSE outside an IF"));
        } else if (first == "CASE" || first == "DEFAULT")
            && stack.last().map(|s| s.0) != Some("SWITCH")
        {
            errors.push(format!("{file}:{line}: {first} outside a SWITCH"));
        }
    }
    for (open, at) in stack {
        errors.push(format!("{file}:{at}: {open} never closed"));
    }
    if folds != 0 {
        errors.push(format!("{file}: ;FOLD and ;ENDFOLD do not pair up"));
    }
    errors
}

#[test]
fn the_krl_files_have_balanced_blocks() {
    let mut errors = Vec::new();
    for file in [
        "deploy/kuka/eki/scpcal_eki.src",
        "deploy/kuka/eki/scpcal_eki.dat",
        "deploy/kuka/kvp/scpcal_kvp.src",
        "deploy/kuka/kvp/scpcal_kvp.dat",
    ] {
        errors.extend(check_blocks(file, &read(file)));
    }
    let globals = read("deploy/kuka/kvp/config_dat_globals.dat");
    // A snippet for $config.dat's DEFDAT: only its folds are checked for balance.
    let wrapped = format!("DEFDAT check\n{globals}\nENDDAT\n");
    errors.extend(check_blocks("config_dat_globals.dat", &wrapped));
    assert!(errors.is_empty(), "{errors:#?}");
}

#[test]
fn the_block_checker_finds_what_is_unbalanced() {
    let bad = "DEF a()\n  IF x THEN\n  LOOP\n  ENDIF\nEND\nDEF b()\n  ELSE\n  IF y\n  ENDIF\n";
    let errors = check_blocks("bad.src", bad);
    assert!(
        errors.iter().any(|e| e.contains("ENDIF closes LOOP")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("ELSE outside")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("IF without THEN")),
        "{errors:?}"
    );
    assert!(
        errors.iter().any(|e| e.contains("never closed")),
        "{errors:?}"
    );
}

/// `(function, tag)` of every `EKI_...("ScpCal", "tag", ...)` call in the program.
fn eki_calls(src: &str) -> Vec<(String, String)> {
    let mut calls = Vec::new();
    for line in src.lines().map(code) {
        let upper = line.to_ascii_uppercase();
        let Some(at) = upper.find("EKI_") else {
            continue;
        };
        let rest = &line[at..];
        let Some(open) = rest.find('(') else { continue };
        let function = rest[..open].to_ascii_uppercase();
        let strings: Vec<&str> = rest[open..].split('"').skip(1).step_by(2).collect();
        assert_eq!(
            strings.first().copied(),
            Some(eki::CHANNEL),
            "{line}: every EKI call names the channel {}",
            eki::CHANNEL
        );
        if let Some(tag) = strings.get(1) {
            calls.push((function, tag.to_string()));
        }
    }
    calls
}

fn channel() -> Element {
    match parse_document(read("deploy/kuka/eki/ScpCal.xml").as_bytes()) {
        Ok(Parsed::Document { element, .. }) => element,
        other => panic!("ScpCal.xml does not parse: {other:?}"),
    }
}

fn section<'a>(channel: &'a Element, name: &str) -> Vec<&'a Element> {
    channel
        .children
        .iter()
        .filter(|c| c.name == name)
        .flat_map(|s| s.children.iter().filter(|x| x.name == "XML"))
        .flat_map(|x| x.children.iter().filter(|e| e.name == "ELEMENT"))
        .collect()
}

fn tags(elements: &[&Element]) -> BTreeSet<String> {
    elements
        .iter()
        .map(|e| {
            e.attribute("Tag")
                .expect("every ELEMENT has a Tag")
                .to_string()
        })
        .collect()
}

fn roots(tags: &BTreeSet<String>) -> BTreeSet<String> {
    tags.iter()
        .map(|t| t.split('/').next().unwrap_or("").to_string())
        .collect()
}

#[test]
fn eki_tags_agree_between_the_program_the_channel_and_the_client() {
    let channel = channel();
    let receive = section(&channel, "RECEIVE");
    let send = section(&channel, "SEND");
    let (receive_tags, send_tags) = (tags(&receive), tags(&send));
    let client_receive: BTreeSet<String> =
        eki::RECEIVE_TAGS.iter().map(|t| t.to_string()).collect();
    let client_send: BTreeSet<String> = eki::SEND_TAGS.iter().map(|t| t.to_string()).collect();
    assert_eq!(
        receive_tags, client_receive,
        "ScpCal.xml RECEIVE vs eki::RECEIVE_TAGS"
    );
    assert_eq!(send_tags, client_send, "ScpCal.xml SEND vs eki::SEND_TAGS");

    let src = read("deploy/kuka/eki/scpcal_eki.src");
    let calls = eki_calls(&src);
    let mut read_by_program = BTreeSet::new();
    let mut set_by_program = BTreeSet::new();
    for (function, tag) in &calls {
        match function.as_str() {
            "EKI_GETINT" | "EKI_GETREAL" | "EKI_GETBOOL" | "EKI_GETSTRING" | "EKI_CHECKBUFFER" => {
                assert!(
                    receive_tags.contains(tag),
                    "{function} {tag}: not in RECEIVE"
                );
                read_by_program.insert(tag.clone());
            }
            "EKI_CLEARBUFFER" => assert!(
                receive_tags.contains(tag) || roots(&receive_tags).contains(tag),
                "{function} {tag}: not a RECEIVE tag or root"
            ),
            "EKI_SETINT" | "EKI_SETREAL" | "EKI_SETBOOL" | "EKI_SETSTRING" => {
                assert!(send_tags.contains(tag), "{function} {tag}: not in SEND");
                set_by_program.insert(tag.clone());
            }
            "EKI_SEND" => assert!(
                roots(&send_tags).contains(tag),
                "EKI_Send {tag}: no such root"
            ),
            other => panic!("{other}: an EKI function this test does not know"),
        }
    }
    // Both ways: every declared value is read / written by the program.
    let typed: BTreeSet<String> = receive
        .iter()
        .filter(|e| e.attribute("Type").is_some())
        .map(|e| e.attribute("Tag").unwrap_or("").to_string())
        .collect();
    assert_eq!(
        typed.difference(&read_by_program).collect::<Vec<_>>(),
        Vec::<&String>::new(),
        "RECEIVE values the program never reads"
    );
    assert_eq!(
        set_by_program, send_tags,
        "SEND tags the program never sets"
    );

    // The event flags the program's interrupts watch are the ones the channel sets.
    let alive = channel
        .children
        .iter()
        .find(|c| c.name == "CONFIGURATION")
        .and_then(|c| c.children.iter().find(|c| c.name == "INTERNAL"))
        .and_then(|c| c.children.iter().find(|c| c.name == "ALIVE"))
        .and_then(|a| a.attribute("Set_Flag"))
        .expect("ALIVE Set_Flag");
    let stop = receive
        .iter()
        .find(|e| e.attribute("Tag") == Some(eki::STOP))
        .and_then(|e| e.attribute("Set_Flag"))
        .expect("ScpStop Set_Flag");
    let upper = src.to_ascii_uppercase();
    assert!(
        upper.contains(&format!("WHEN $FLAG[{alive}]==FALSE")),
        "lost-link interrupt on $FLAG[{alive}]"
    );
    assert!(
        upper.contains(&format!("WHEN $FLAG[{stop}]==TRUE")),
        "STOP interrupt on $FLAG[{stop}]"
    );

    // The client's documents carry exactly the RECEIVE tags.
    let doc = EkiCommand::Move {
        seq: 1,
        vel_pct: 10.0,
        axes_deg: [0.0; 6],
    }
    .to_document();
    for tag in &receive_tags {
        let expected = tag.as_str() != eki::STOP;
        assert_eq!(doc.has(tag), expected, "{tag} in the move document");
    }
    assert_eq!(EkiCommand::Stop.to_document().name, eki::STOP);
}

/// Identifiers `SCP_...` (any case) in `text`, upper-cased.
fn scp_names(text: &str) -> BTreeSet<String> {
    let upper = text.to_ascii_uppercase();
    let bytes = upper.as_bytes();
    let mut names = BTreeSet::new();
    let mut i = 0;
    while let Some(at) = upper[i..].find("SCP_") {
        let start = i + at;
        let before_ok =
            start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_');
        let mut end = start;
        while end < bytes.len() && (bytes[end].is_ascii_alphanumeric() || bytes[end] == b'_') {
            end += 1;
        }
        if before_ok {
            names.insert(upper[start..end].to_string());
        }
        i = end;
    }
    names
}

#[test]
fn kvp_globals_agree_between_config_dat_the_program_and_the_client() {
    let globals_text: String = read("deploy/kuka/kvp/config_dat_globals.dat")
        .lines()
        .map(code)
        .collect::<Vec<_>>()
        .join("\n");
    let mut declared = BTreeSet::new();
    let mut struc_fields = Vec::new();
    for line in globals_text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().map(|w| w.to_ascii_uppercase()).as_deref() {
            Some("DECL") => {
                let name = words[2]
                    .split('=')
                    .next()
                    .unwrap_or("")
                    .to_ascii_uppercase();
                declared.insert(name);
            }
            Some("STRUC") => {
                // STRUC NAME TYPE a,b,c,TYPE d
                for part in words[2..].join(" ").split(',') {
                    let field = part.split_whitespace().last().unwrap_or("");
                    struc_fields.push(field.to_ascii_uppercase());
                }
            }
            _ => {}
        }
    }
    let client: BTreeSet<String> = vars::GLOBALS.iter().map(|g| g.to_string()).collect();
    assert_eq!(declared, client, "config_dat_globals.dat vs vars::GLOBALS");
    assert_eq!(struc_fields, vars::STATE_FIELDS, "SCP_STATE_T fields");

    let src = read("deploy/kuka/kvp/scpcal_kvp.src");
    let dat = read("deploy/kuka/kvp/scpcal_kvp.dat");
    let module_data = scp_names(&dat);
    let used = scp_names(&src.lines().map(code).collect::<Vec<_>>().join("\n"));
    let subprograms: BTreeSet<String> = src
        .lines()
        .map(code)
        .filter_map(|l| {
            let mut words = l.split_whitespace();
            match words.next()?.to_ascii_uppercase().as_str() {
                "DEF" => words.next(),
                "DEFFCT" => words.nth(1),
                _ => None,
            }
        })
        .map(|w| w.split('(').next().unwrap_or("").to_ascii_uppercase())
        .collect();
    for name in &used {
        assert!(
            client.contains(name) || module_data.contains(name) || subprograms.contains(name),
            "scpcal_kvp.src uses {name}, declared neither in config_dat_globals.dat nor scpcal_kvp.dat"
        );
    }
    // Every global but the version (only scpcal reads it) is the program's business.
    for global in vars::GLOBALS.iter().filter(|g| **g != vars::VERSION) {
        assert!(used.contains(*global), "scpcal_kvp.src never uses {global}");
    }
    // SCP_STATE.<field> only with declared fields.
    let upper = src.to_ascii_uppercase();
    for piece in upper.split("SCP_STATE.").skip(1) {
        let field: String = piece
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric())
            .collect();
        assert!(
            vars::STATE_FIELDS.contains(&field.as_str()),
            "SCP_STATE.{field}"
        );
    }
}
