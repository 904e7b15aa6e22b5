//! TOML errors in one line, with the line and column and, for a key or value the document's
//! types refuse, the full dotted key (the parser's own text spans several lines, with a drawing
//! of the place).

/// Parses a TOML document into `T`; the error is one line with the line and column and, for a
/// key or value the document's types refuse, the full dotted key
/// (`line 2, column 1: pipeline.safety.max_tool_speed_mps: unknown field …`).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    let de = toml::Deserializer::parse(text).map_err(|e| toml_error(text, &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let line = toml_error(text, &inner);
        // `.` is the document itself: nothing to add.
        if path.is_empty() || path == "." {
            return line;
        }
        match line.split_once(": ") {
            Some((at, what)) if at.starts_with("line ") => format!("{at}: {path}: {what}"),
            _ => format!("{path}: {line}"),
        }
    })
}

/// One line for a TOML error: where (line and column, from the error's span) and what.
pub fn toml_error(text: &str, e: &toml::de::Error) -> String {
    let what = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = text.get(..span.start).unwrap_or(text);
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {column}: {what}")
        }
        None => what,
    }
}
