//! Keyset paging shared by the list calls of this module and of the fleet calls.
//!
//! A cursor is the sort key of the last item of a page, tagged with the kind of list it came
//! from and hex-encoded. It is opaque to clients: they pass back `next_cursor` unchanged. Keyset
//! (not offset) paging means a page never skips or repeats an item when new items arrive while
//! a client pages.

use crate::app::pb;
use crate::error::{ApiError, ApiResult};

/// Items per page when the request gives no limit.
pub(crate) const DEFAULT_LIMIT: u32 = 50;
/// Items per page at most; larger limits are lowered to this.
pub(crate) const MAX_LIMIT: u32 = 1000;

/// Cursors longer than this are refused before decoding (a real one is well under 200).
const MAX_CURSOR_LEN: usize = 1024;
/// Separates the parts of a cursor; no sort key contains it (ids are hex, times RFC 3339,
/// vehicle names letters, digits, `-`, `_` and `.`).
const SEP: char = '\u{1f}';

/// The page size of `page`: [`DEFAULT_LIMIT`] when absent or 0, at most [`MAX_LIMIT`].
pub(crate) fn limit(page: Option<&pb::Page>) -> u32 {
    match page.map(|p| p.limit) {
        None | Some(0) => DEFAULT_LIMIT,
        Some(n) => n.min(MAX_LIMIT),
    }
}

/// The cursor after an item whose sort key is `parts`, in a list of `kind`.
pub(crate) fn encode(kind: &str, parts: &[&str]) -> String {
    let mut s = String::from(kind);
    for p in parts {
        s.push(SEP);
        s.push_str(p);
    }
    hex::encode(s.as_bytes())
}

/// The sort key of `page.cursor`, which must come from a list of `kind` with `n` key parts;
/// `None` when the request starts at the first page.
pub(crate) fn decode(
    page: Option<&pb::Page>,
    kind: &str,
    n: usize,
) -> ApiResult<Option<Vec<String>>> {
    let cursor = match page {
        Some(p) if !p.cursor.is_empty() => p.cursor.as_str(),
        _ => return Ok(None),
    };
    let bad = || {
        ApiError::invalid(
            "page.cursor",
            "this cursor was not returned by this list call; pass back `next_cursor` of the \
             previous page unchanged, or leave it empty for the first page",
        )
    };
    if cursor.len() > MAX_CURSOR_LEN {
        return Err(bad());
    }
    let bytes = hex::decode(cursor).map_err(|_| bad())?;
    let text = String::from_utf8(bytes).map_err(|_| bad())?;
    let mut parts = text.split(SEP);
    if parts.next() != Some(kind) {
        return Err(bad());
    }
    let parts: Vec<String> = parts.map(str::to_string).collect();
    if parts.len() != n || parts.iter().any(String::is_empty) {
        return Err(bad());
    }
    Ok(Some(parts))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn page(limit: u32, cursor: &str) -> pb::Page {
        pb::Page {
            limit,
            cursor: cursor.into(),
        }
    }

    #[test]
    fn limits_default_to_fifty_and_are_capped_at_one_thousand() {
        assert_eq!(limit(None), 50);
        assert_eq!(limit(Some(&page(0, ""))), 50);
        assert_eq!(limit(Some(&page(7, ""))), 7);
        assert_eq!(limit(Some(&page(5000, ""))), 1000);
    }

    #[test]
    fn a_cursor_decodes_to_its_parts_only_in_its_own_kind_of_list() {
        let c = encode("m", &["2026-12-13T08:00:00.000Z", "abc"]);
        let parts = decode(Some(&page(0, &c)), "m", 2).unwrap().unwrap();
        assert_eq!(parts, ["2026-12-13T08:00:00.000Z", "abc"]);
        for (kind, n) in [("v", 2), ("m", 1)] {
            let e = decode(Some(&page(0, &c)), kind, n).unwrap_err();
            assert_eq!(e.field.as_deref(), Some("page.cursor"));
        }
        for garbage in ["zz", "6d", &"a".repeat(5000)] {
            let e = decode(Some(&page(0, garbage)), "m", 2).unwrap_err();
            assert_eq!(e.field.as_deref(), Some("page.cursor"), "{garbage}");
        }
        assert_eq!(decode(Some(&page(3, "")), "m", 2).unwrap(), None);
        assert_eq!(decode(None, "m", 2).unwrap(), None);
    }
}
