//! The skeleton tree: from caller-given parents, or automatically as the
//! minimum spanning tree over the plausible segment pairs weighted by their
//! universal-joint (SCoRE) residual relative to the segments' size.
//!
//! A pair is plausible when it has at least `min_common_frames` frames
//! valid in both, the segments rotate with respect to each other
//! (≥ `min_rotation_deg`, otherwise any point fits) and the residual is at
//! most `max_relative_residual` × the larger segment's size. Parts that no
//! plausible pair connects are then joined by their best remaining pairs
//! (enough common frames and rotation, any residual), each with a warning;
//! segments without even such a pair become extra roots (warning too).
//!
//! Root: the one the caller names; otherwise the segment with most
//! neighbours in the tree, ties broken by centrality (smallest largest hop
//! count to the others), then by size. For a single chain the middle
//! segment wins, so name the root there.

use super::system::PairSystem;
use super::{centre_residual, universal, JointOptions};
use crate::error::{Error, Result};
use crate::motion::RigidMotion;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct TreeEdge {
    pub parent: usize,
    pub child: usize,
    /// Universal-joint residual of the pair (capture units), NaN when the
    /// pair has too few common frames to estimate it.
    pub residual: f64,
    /// Residual / larger segment size.
    pub relative: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Tree {
    pub root: usize,
    /// Parent of each segment, None for roots.
    pub parents: Vec<Option<usize>>,
    /// Edges in parents-first (breadth-first) order.
    pub edges: Vec<TreeEdge>,
    /// Segments in parents-first order (every root's component).
    pub order: Vec<usize>,
    pub warnings: Vec<String>,
}

fn pair_residual(
    m1: &RigidMotion,
    m2: &RigidMotion,
    options: &JointOptions,
) -> Option<(PairSystem, f64)> {
    let sys = PairSystem::new(m1, m2).ok()?;
    let j = universal::universal(&sys, m1, m2, options);
    let r = centre_residual(&sys, m1, m2, &j.centre_parent, &j.centre_child);
    Some((sys, r))
}

fn find(p: &mut [usize], mut x: usize) -> usize {
    while p[x] != x {
        p[x] = p[p[x]];
        x = p[x];
    }
    x
}

/// How the warning about a tree of several components begins.
pub const NOT_CONNECTED: &str = "the skeleton is not connected";

/// Build the tree. `names[i]`, `motions[i]`, `sizes[i]` describe segment i;
/// `parents` are (parent, child) name pairs when given (the order of
/// `Body::tree` and of the segment-map files).
pub fn build_tree(
    names: &[String],
    motions: &[&RigidMotion],
    sizes: &[f64],
    parents: Option<&[(String, String)]>,
    root: Option<&str>,
    options: &JointOptions,
) -> Result<Tree> {
    let n = names.len();
    if n == 0 {
        return Err(Error::invalid("no segments to build a tree from"));
    }
    if motions.len() != n || sizes.len() != n {
        return Err(Error::invalid(
            "tree: names, motions and sizes must have the same length",
        ));
    }
    let index = |s: &str, what: &str| -> Result<usize> {
        names.iter().position(|x| x == s).ok_or_else(|| {
            Error::invalid(format!(
                "{what} {s:?} is not a segment (segments: {})",
                names.join(", ")
            ))
        })
    };
    let root_idx = root.map(|r| index(r, "root")).transpose()?;
    let mut warnings = Vec::new();
    let (adj, fixed_parent) = match parents {
        Some(pairs) => {
            let par = given_parents(names, pairs, root_idx, &index)?;
            (adjacency(&par), Some(par))
        }
        None => (
            spanning_tree(names, motions, sizes, options, &mut warnings),
            None,
        ),
    };
    let g = Graph {
        adj: &adj,
        sizes,
        root: root_idx,
        fixed_parent: fixed_parent.as_deref(),
    };
    let (comp, comps) = g.components();
    let mut comp_roots: Vec<usize> = comps.iter().map(|m| g.pick_root(m)).collect();
    // Main component: the named root's, else the largest.
    let main = match root_idx {
        Some(r) => comp[r],
        None => (0..comps.len())
            .max_by(|&a, &b| comps[a].len().cmp(&comps[b].len()).then(b.cmp(&a)))
            .unwrap(),
    };
    let root_main = comp_roots[main];
    comp_roots.swap(0, main);
    if comps.len() > 1 {
        let others: Vec<&str> = comp_roots[1..].iter().map(|&r| names[r].as_str()).collect();
        let why = if fixed_parent.is_some() {
            "the parents given do not connect them to the rest"
        } else {
            "no plausible joint to the rest"
        };
        warnings.push(format!(
            "{NOT_CONNECTED}: {} extra root(s) {} ({why}); their bones get no parent",
            others.len(),
            others.join(", ")
        ));
    }
    let (par, order, edges) = orient(&adj, &comp_roots, motions, sizes, options);
    Ok(Tree {
        root: root_main,
        parents: par,
        edges,
        order,
        warnings,
    })
}

/// The parent of each segment from (parent, child) name pairs, checked:
/// no self-parents, no second parent, no cycle, no parent for the root.
fn given_parents(
    names: &[String],
    pairs: &[(String, String)],
    root_idx: Option<usize>,
    index: &dyn Fn(&str, &str) -> Result<usize>,
) -> Result<Vec<Option<usize>>> {
    let n = names.len();
    let mut par = vec![None; n];
    for (p, c) in pairs {
        let ci = index(c, "parents: child")?;
        let pi = index(p, "parents: parent")?;
        if ci == pi {
            return Err(Error::invalid(format!("segment {c:?} is its own parent")));
        }
        if par[ci].is_some() {
            return Err(Error::invalid(format!("segment {c:?} has two parents")));
        }
        par[ci] = Some(pi);
    }
    // Cycle check: walking up from any segment must end.
    for (s, name) in names.iter().enumerate() {
        let mut x = s;
        for _ in 0..=n {
            match par[x] {
                Some(p) => x = p,
                None => break,
            }
        }
        if par[x].is_some() {
            return Err(Error::invalid(format!(
                "the parents given form a cycle through segment {name:?}"
            )));
        }
    }
    if let Some(r) = root_idx {
        if let Some(p) = par[r] {
            return Err(Error::invalid(format!(
                "root {:?} was given a parent ({:?})",
                names[r], names[p]
            )));
        }
    }
    Ok(par)
}

fn adjacency(par: &[Option<usize>]) -> Vec<Vec<usize>> {
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); par.len()];
    for (c, p) in par.iter().enumerate() {
        if let Some(p) = *p {
            adj[c].push(p);
            adj[p].push(c);
        }
    }
    adj
}

/// Kruskal over the plausible pairs (module docs), then the best
/// implausible ones to join what is still apart, each with a warning.
fn spanning_tree(
    names: &[String],
    motions: &[&RigidMotion],
    sizes: &[f64],
    options: &JointOptions,
    warnings: &mut Vec<String>,
) -> Vec<Vec<usize>> {
    let n = names.len();
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut cand = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let size = sizes[a].max(sizes[b]).max(1e-300);
            let Some((sys, res)) = pair_residual(motions[a], motions[b], options) else {
                continue;
            };
            let rel = res / size;
            if sys.frames.len() >= options.min_common_frames
                && sys.rotation_spread.to_degrees() >= options.min_rotation_deg
            {
                cand.push((rel, a, b));
            }
        }
    }
    cand.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut uf: Vec<usize> = (0..n).collect();
    // Plausible pairs first (the minimum spanning tree proper), then, to
    // join what is still apart, the best implausible ones with a warning.
    for plausible in [true, false] {
        for &(rel, a, b) in &cand {
            if (rel <= options.max_relative_residual) != plausible {
                continue;
            }
            let (ra, rb) = (find(&mut uf, a), find(&mut uf, b));
            if ra != rb {
                uf[ra] = rb;
                adj[a].push(b);
                adj[b].push(a);
                if !plausible {
                    warnings.push(format!(
                        "segments {:?} and {:?} joined although their joint residual is \
                         {:.0}% of the segment size (limit {:.0}%): no better link \
                         between their parts of the skeleton",
                        names[a],
                        names[b],
                        100.0 * rel,
                        100.0 * options.max_relative_residual
                    ));
                }
            }
        }
    }
    adj
}

/// The undirected skeleton graph and what picks its roots.
struct Graph<'a> {
    adj: &'a [Vec<usize>],
    sizes: &'a [f64],
    root: Option<usize>,
    fixed_parent: Option<&'a [Option<usize>]>,
}

impl Graph<'_> {
    /// Component id of each segment, and each component's members.
    fn components(&self) -> (Vec<usize>, Vec<Vec<usize>>) {
        let n = self.adj.len();
        let mut comp = vec![usize::MAX; n];
        let mut comps: Vec<Vec<usize>> = Vec::new();
        for s in 0..n {
            if comp[s] != usize::MAX {
                continue;
            }
            let id = comps.len();
            let mut members = vec![s];
            comp[s] = id;
            let mut k = 0;
            while k < members.len() {
                let x = members[k];
                for &y in &self.adj[x] {
                    if comp[y] == usize::MAX {
                        comp[y] = id;
                        members.push(y);
                    }
                }
                k += 1;
            }
            comps.push(members);
        }
        (comp, comps)
    }

    /// Largest hop count from `from` to the segments it reaches.
    fn hops(&self, from: usize) -> usize {
        let mut d = vec![usize::MAX; self.adj.len()];
        d[from] = 0;
        let mut q = vec![from];
        let mut k = 0;
        let mut far = 0;
        while k < q.len() {
            let x = q[k];
            far = far.max(d[x]);
            for &y in &self.adj[x] {
                if d[y] == usize::MAX {
                    d[y] = d[x] + 1;
                    q.push(y);
                }
            }
            k += 1;
        }
        far
    }

    /// A component's root (module docs).
    fn pick_root(&self, members: &[usize]) -> usize {
        if let Some(r) = self.root {
            if members.contains(&r) {
                return r;
            }
        }
        if let Some(par) = self.fixed_parent {
            if let Some(&r) = members.iter().find(|&&m| par[m].is_none()) {
                return r;
            }
        }
        let (adj, sizes) = (self.adj, self.sizes);
        *members
            .iter()
            .min_by(|&&a, &&b| {
                adj[b]
                    .len()
                    .cmp(&adj[a].len())
                    .then(self.hops(a).cmp(&self.hops(b)))
                    .then(sizes[b].total_cmp(&sizes[a]))
                    .then(a.cmp(&b))
            })
            .expect("non-empty component")
    }
}

/// Orient the graph breadth-first from the roots: parents, the
/// parents-first order and the edges with their residuals.
#[allow(clippy::type_complexity)]
fn orient(
    adj: &[Vec<usize>],
    roots: &[usize],
    motions: &[&RigidMotion],
    sizes: &[f64],
    options: &JointOptions,
) -> (Vec<Option<usize>>, Vec<usize>, Vec<TreeEdge>) {
    let n = adj.len();
    let mut par = vec![None; n];
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut edges = Vec::new();
    for &r in roots {
        seen[r] = true;
        order.push(r);
        let mut k = order.len() - 1;
        while k < order.len() {
            let x = order[k];
            let mut kids: Vec<usize> = adj[x].iter().copied().filter(|&y| !seen[y]).collect();
            kids.sort_unstable();
            for y in kids {
                seen[y] = true;
                par[y] = Some(x);
                order.push(y);
                let size = sizes[x].max(sizes[y]).max(1e-300);
                let res = pair_residual(motions[x], motions[y], options).map_or(f64::NAN, |r| r.1);
                edges.push(TreeEdge {
                    parent: x,
                    child: y,
                    residual: res,
                    relative: res / size,
                });
            }
            k += 1;
        }
    }
    (par, order, edges)
}
