//! The label-prefix rule, the one used by the core's `SegmentSpec::Prefix`,
//! the CLI and the add-on: a label `<segment>_<marker>` belongs to segment
//! `<segment>`, the part before its **last** `_` (`R_thigh_M01` →
//! `R_thigh`). Both parts must be non-empty: `_x` (no segment) and
//! `thigh_` (no marker) have no prefix, and are left unassigned like labels
//! without `_` (`LASI`). No segment is ever named "".

/// The segment part of a label, or None when it has no prefix.
pub fn segment_of(label: &str) -> Option<&str> {
    let k = label.rfind('_')?;
    (k > 0 && k + 1 < label.len()).then(|| &label[..k])
}

/// Labels grouped by prefix: groups in order of first appearance, each
/// with its label indices in label order; and the indices without prefix.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PrefixGroups {
    pub groups: Vec<(String, Vec<usize>)>,
    pub unprefixed: Vec<usize>,
}

/// Group `labels` by `segment_of`.
pub fn group<S: AsRef<str>>(labels: &[S]) -> PrefixGroups {
    let mut out = PrefixGroups::default();
    for (i, l) in labels.iter().enumerate() {
        match segment_of(l.as_ref()) {
            Some(name) => match out.groups.iter_mut().find(|g| g.0 == name) {
                Some(g) => g.1.push(i),
                None => out.groups.push((name.to_string(), vec![i])),
            },
            None => out.unprefixed.push(i),
        }
    }
    out
}

/// The error when no prefix group can be fitted (`unprefixed` of `total`
/// labels had no prefix).
pub fn no_groups_message(unprefixed: usize, total: usize) -> String {
    format!(
        "no segments: no group of at least {} markers shares a segment prefix \
         (labels like R_thigh_M01, R_thigh_M02, R_thigh_M03 make segment R_thigh; \
         {unprefixed} of {total} labels have no prefix); name the segments explicitly \
         ({{segment: [marker labels]}})",
        super::policy::MIN_MARKERS
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_underscore_with_both_parts_non_empty() {
        assert_eq!(segment_of("R_thigh_M01"), Some("R_thigh"));
        assert_eq!(segment_of("pelvis_A"), Some("pelvis"));
        assert_eq!(segment_of("LASI"), None);
        assert_eq!(segment_of("_x"), None);
        assert_eq!(segment_of("thigh_"), None);
        assert_eq!(segment_of("_"), None);
        assert_eq!(segment_of("a__b"), Some("a_"));
    }

    #[test]
    fn groups_in_order_of_first_appearance() {
        let g = group(&["b_1", "LASI", "a_1", "b_2", "_x"]);
        assert_eq!(
            g.groups,
            vec![("b".to_string(), vec![0, 3]), ("a".to_string(), vec![2])]
        );
        assert_eq!(g.unprefixed, vec![1, 4]);
    }
}
