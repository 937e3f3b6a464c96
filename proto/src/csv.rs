//! CSV lines as RFC 4180 writes them (the report of the HTTP API, `server replay --format csv`,
//! the classifier reports): a field holding a comma, a quote or a line break is quoted, its
//! quotes doubled. Class names and robot ids cannot hold those, but a hand-edited file can.

/// Appends `fields` as one CSV line (with its `\n`) to `out`.
pub fn line<S: AsRef<str>>(out: &mut String, fields: &[S]) {
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let f = f.as_ref();
        if f.contains([',', '"', '\n', '\r']) {
            out.push('"');
            out.push_str(&f.replace('"', "\"\""));
            out.push('"');
        } else {
            out.push_str(f);
        }
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    #[test]
    fn quotes_when_needed() {
        let mut s = String::new();
        super::line(&mut s, &["plain", "a,b", "say \"hi\"", "x\ny", ""]);
        assert_eq!(s, "plain,\"a,b\",\"say \"\"hi\"\"\",\"x\ny\",\n");
    }
}
