//! JUnit XML, for CI systems that display test results.

use crate::report::{Report, Status};
use std::fmt::Write;

/// One `<testsuite>` per report (named after the tool), one `<testcase>` per check; failures
/// carry `<failure message=…>`, skipped checks `<skipped message=…/>`.
pub fn junit_xml(reports: &[Report]) -> String {
    let count = |status: Status| {
        reports
            .iter()
            .flat_map(|r| &r.checks)
            .filter(|c| c.status == status)
            .count()
    };
    let tests: usize = reports.iter().map(|r| r.checks.len()).sum();
    let mut xml = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    // Writing to a String cannot fail; `let _ =` says so instead of unwrapping.
    let _ = writeln!(
        xml,
        "<testsuites name=\"trex-conformance\" tests=\"{tests}\" failures=\"{}\" skipped=\"{}\">",
        count(Status::Fail),
        count(Status::Skip)
    );
    for report in reports {
        write_suite(&mut xml, report);
    }
    xml.push_str("</testsuites>\n");
    xml
}

fn write_suite(xml: &mut String, report: &Report) {
    let count = |status: Status| report.checks.iter().filter(|c| c.status == status).count();
    let tool = escape(&report.tool);
    let time = report
        .timing
        .as_ref()
        .map(|t| format!(" time=\"{:.6}\"", t.p50_s))
        .unwrap_or_default();
    let _ = writeln!(
        xml,
        "  <testsuite name=\"{tool}\" tests=\"{}\" failures=\"{}\" errors=\"0\" skipped=\"{}\"{time}>",
        report.checks.len(),
        count(Status::Fail),
        count(Status::Skip)
    );
    let _ = writeln!(
        xml,
        "    <properties><property name=\"library\" value=\"{}\"/></properties>",
        escape(&report.library.display().to_string())
    );
    for check in &report.checks {
        let name = escape(&check.name);
        let reason = escape(&check.reason);
        let open = format!("    <testcase classname=\"trex_conformance.{tool}\" name=\"{name}\"");
        let _ = match check.status {
            Status::Pass => writeln!(xml, "{open}/>"),
            Status::Fail => writeln!(
                xml,
                "{open}>\n      <failure message=\"{reason}\">{reason}</failure>\n    </testcase>"
            ),
            Status::Skip => writeln!(
                xml,
                "{open}>\n      <skipped message=\"{reason}\"/>\n    </testcase>"
            ),
        };
    }
    xml.push_str("  </testsuite>\n");
}

/// Escapes text for an attribute or element. Characters XML 1.0 cannot hold at all (most
/// control characters, e.g. from a plugin's stderr) become U+FFFD.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\t' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::CheckResult;

    #[test]
    fn failures_and_skips_are_marked_and_escaped() {
        let report = Report {
            tool: "A&B".into(),
            library: "/x/<lib>.so".into(),
            checks: vec![
                CheckResult::new("loads", Status::Pass, "ok"),
                CheckResult::new("output", Status::Fail, "'x' < \"y\"\u{1b}[0m"),
                CheckResult::new("no depth", Status::Skip, "no depth"),
            ],
            timing: None,
        };
        let xml = junit_xml(&[report]);
        assert!(
            xml.contains(
                "<testsuite name=\"A&amp;B\" tests=\"3\" failures=\"1\" errors=\"0\" skipped=\"1\">"
            ),
            "{xml}"
        );
        assert!(xml.contains("value=\"/x/&lt;lib&gt;.so\""), "{xml}");
        assert!(
            xml.contains("<failure message=\"&apos;x&apos; &lt; &quot;y&quot;\u{FFFD}[0m\">"),
            "{xml}"
        );
        assert!(xml.contains("<skipped message=\"no depth\"/>"), "{xml}");
        assert!(xml.contains("name=\"loads\"/>"), "{xml}");
    }
}
