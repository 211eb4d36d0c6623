//! Phase "open-boundary transfer", after the step is committed: the outlet
//! buffer's velocities for the next step (Orlanski or frozen), the buffer
//! pressures from their links, then the particles that crossed the inlet
//! and outlet lines change sets; a cached PPE preconditioner is carried
//! over to the new numbering.

use super::ghosts::{buffers::BufferState, OpenBoundary};
use isph_core::Particles;
use isph_ppe::PpeSolver;

/// Advance the buffers of `ob` over a step of `dt` that started at
/// `t_start` and ended at `t_end`; `links`: each buffer particle's closest
/// fluid particle at the start of the step, `fluid`: the committed fluid.
pub fn transfer(
    ob: &mut OpenBoundary,
    links: &BufferState,
    dt: f64,
    t_start: f64,
    t_end: f64,
    fluid: &mut Particles,
    ppe: &mut PpeSolver,
) {
    let links = &links.links;
    let mut buf1 = ob.moved(dt, t_start);
    ob.channel
        .update_outlet_velocities(dt, &fluid.pos, &fluid.vel, &mut buf1, links);
    for (k, &f) in links.iter().enumerate() {
        buf1.p[k] = fluid.p[f as usize];
    }
    let old_ids = fluid.id.clone();
    let buffer_links: Vec<(u64, u32)> =
        buf1.id.iter().copied().zip(links.iter().copied()).collect();
    ob.buffers = buf1;
    let before = ob.totals;
    ob.channel
        .transfer(t_end, fluid, &mut ob.buffers, &mut ob.totals);
    let t = ob.totals;
    if (t.entered, t.left, t.returned) != (before.entered, before.left, before.returned) {
        // the fluid was renumbered: carry the preconditioner over, a
        // particle from a buffer sharing its link's coarse correction
        let (old_of_new, proxy) = transfer_renumbering(&old_ids, &buffer_links, &fluid.id);
        ppe.renumber_with_proxies(&old_of_new, &proxy);
    }
}

/// The fluid's renumbering by a buffer transfer, for
/// [`PpeSolver::renumber_with_proxies`]: `old_of_new[i]` is the old index of
/// new fluid particle `i` (found by id), `u32::MAX` for a particle that came
/// from a buffer, whose proxy is its link (the closest fluid particle at the
/// start of the step). A transfer keeps the surviving fluid in order and
/// appends the newcomers, so one forward walk finds them in O(n); an order
/// it does not expect falls back to a hash map.
fn transfer_renumbering(
    old_ids: &[u64],
    buffer_links: &[(u64, u32)],
    new_ids: &[u64],
) -> (Vec<u32>, Vec<u32>) {
    let from_buffer: std::collections::HashMap<u64, u32> = buffer_links.iter().copied().collect();
    let mut old_of_new = vec![u32::MAX; new_ids.len()];
    let mut proxy = vec![u32::MAX; new_ids.len()];
    let mut j = 0;
    let mut index: Option<std::collections::HashMap<u64, u32>> = None;
    for (i, id) in new_ids.iter().enumerate() {
        if let Some(&link) = from_buffer.get(id) {
            proxy[i] = link;
            continue;
        }
        if index.is_none() {
            while j < old_ids.len() && old_ids[j] != *id {
                j += 1;
            }
            if j < old_ids.len() {
                old_of_new[i] = j as u32;
                j += 1;
                continue;
            }
            index = Some(
                old_ids
                    .iter()
                    .enumerate()
                    .map(|(k, &v)| (v, k as u32))
                    .collect(),
            );
        }
        if let Some(&k) = index.as_ref().and_then(|m| m.get(id)) {
            old_of_new[i] = k;
        }
    }
    (old_of_new, proxy)
}

#[cfg(test)]
mod tests {
    use super::transfer_renumbering;

    #[test]
    fn transfer_renumbering_finds_survivors_and_proxies() {
        let old = [10u64, 11, 12, 13, 14];
        let links = [(20u64, 3u32), (21, 0)];
        // 12 left to the outlet, 20 came in from the inlet buffer
        let (o, p) = transfer_renumbering(&old, &links, &[10, 11, 13, 14, 20]);
        assert_eq!(o, vec![0, 1, 3, 4, u32::MAX]);
        assert_eq!(p[4], 3);
        assert!(p[..4].iter().all(|&q| q == u32::MAX));
        // an order the walk does not expect: the hash-map fallback
        let (o, p) = transfer_renumbering(&old, &links, &[13, 21, 10, 14]);
        assert_eq!(o, vec![3, u32::MAX, 0, 4]);
        assert_eq!(p[1], 0);
    }
}
