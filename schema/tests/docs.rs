//! docs/log-format.md cannot drift from the definitions in schema::log.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

fn section(doc: &str, name: &str) -> String {
    let begin = format!("<!-- BEGIN GENERATED: {name} -->\n");
    let end = format!("<!-- END GENERATED: {name} -->");
    let a = doc.find(&begin).unwrap_or_else(|| panic!("docs/log-format.md lacks the {name} section")) + begin.len();
    let b = doc[a..].find(&end).unwrap() + a;
    doc[a..b].to_string()
}

#[test]
fn log_format_doc_matches_schema() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/log-format.md")).unwrap();
    assert_eq!(
        section(&doc, "channels"),
        schema::log::channel_table_markdown(),
        "regenerate the channel table from schema::log::CHANNELS"
    );
    assert_eq!(
        section(&doc, "run-metadata"),
        schema::log::metadata_table_markdown(),
        "regenerate the metadata table from schema::log::RUN_METADATA_KEYS"
    );
}

#[test]
fn every_documented_predicate_exists() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/skill-graph-format.md")).unwrap();
    for p in schema::condition::PREDICATES {
        assert!(
            doc.contains(&format!("`{}(", p.name)),
            "docs/skill-graph-format.md does not document predicate {}",
            p.name
        );
    }
}

#[test]
fn tables_doc_matches_schema() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/tables.md")).unwrap();
    assert_eq!(
        section(&doc, "tables"),
        schema::tables::tables_markdown(),
        "regenerate docs/tables.md from schema::tables (SKILLBASE_REGEN_DOCS=1 cargo test -p schema --test docs)"
    );
}

#[test]
fn regenerate_docs_when_asked() {
    if std::env::var_os("SKILLBASE_REGEN_DOCS").is_none() {
        return;
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/tables.md");
    let doc = std::fs::read_to_string(path).unwrap();
    let begin = "<!-- BEGIN GENERATED: tables -->\n";
    let end = "<!-- END GENERATED: tables -->";
    let a = doc.find(begin).unwrap() + begin.len();
    let b = doc.find(end).unwrap();
    std::fs::write(path, format!("{}{}{}", &doc[..a], schema::tables::tables_markdown(), &doc[b..])).unwrap();
}
