//! The grain pass: per-grain force sums (with the imports from other chunks and the bottom
//! wall), the end of one step and the start of the next.

use glam::DVec2;

use super::PassResult;
use super::external::{ExternalForce, GrainRef};
use super::pairs::{Acc, ChunkScratch};
use crate::contact::ContactModel;

/// Constants of a pass.
pub(crate) struct PassFlags {
    pub dt: f64,
    pub acc: DVec2,
    pub height: f64,
    pub bottom_wall: bool,
}

/// One chunk of grains (all slices start at grain `base`).
pub(crate) struct GrainChunk<'a, M: ContactModel> {
    pub base: usize,
    /// Grains per chunk.
    pub chunk: usize,
    pub pos: &'a mut [DVec2],
    pub vel: &'a mut [DVec2],
    pub vel_end: &'a mut [DVec2],
    pub spin: &'a mut [f64],
    pub force: &'a mut [DVec2],
    pub torque: &'a mut [f64],
    pub whist: &'a mut [M::History],
    pub dva: &'a mut [DVec2],
    pub acc: &'a mut [Acc],
    pub x_ref: &'a [DVec2],
    /// Squared displacement allowance of each grain since the last build.
    pub allow2: &'a [f64],
    pub ext: &'a [[f64; 4]],
    pub radius: &'a [f64],
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub wall_pair: &'a [M::Pair],
}

/// Force sums and integration of one chunk of grains.
///
/// `FORCES`: sum the pair forces of this chunk, the imports and the bottom wall; `KICK_END`:
/// finish the current step; `START_NEXT`: begin the next one. Without a velocity-dependent
/// force (`E::DRAG` false) this is velocity Verlet (half kicks around the drift; `vel` holds
/// v(n+½) between passes). With it, `START_NEXT` integrates the drag together with the
/// step-start acceleration a_n ([`ExternalForce::flow`]), drifts with the step-averaged
/// velocity (kept in `vel` for the dashpots) and keeps v(dt) in `vel_end`; `KICK_END` then adds
/// the trapezoidal correction (a_{n+1} − a_n) dt/2 (the contact force of the step start is
/// kept in `force`). Spin is always integrated by half kicks (no drag torque).
#[inline(never)]
pub(crate) fn grain_chunk<
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
>(
    model: &M,
    ext: &E,
    fl: &PassFlags,
    c: GrainChunk<'_, M>,
    scratch: &[ChunkScratch],
) -> PassResult {
    let h = 0.5 * fl.dt;
    let dt = fl.dt;
    let mut res = PassResult::EMPTY;
    if FORCES {
        // contributions from pairs owned by other chunks, in fixed source-chunk order
        let me = c.base / c.chunk;
        for src in scratch {
            if let Some(list) = src.exports.get(me) {
                for e in list {
                    let a = &mut c.acc[e.target as usize - c.base];
                    a.f += e.f;
                    a.tq += e.tq;
                }
            }
        }
    }
    let mut bad = false;
    let mut maxd = 0.0f64;
    let mut floor = 0u64;
    let mut top_hits = 0u64;
    let mut moved_out = false;
    for o in 0..c.pos.len() {
        let r = c.radius[o];
        let p = c.pos[o];
        let im = c.inv_mass[o];
        // glued grains (inverse mass 0) are masked instead of skipped: no branch
        let mobile = (im > 0.0) as u8 as f64;
        // the contact force of the step start (kept from the last pass): needed by the drag
        // path's correction, and by any pass that does not compute forces itself
        let f_old = if E::DRAG || !FORCES {
            c.force[o]
        } else {
            DVec2::ZERO
        };
        let (mut fo, mut to) = if FORCES {
            (DVec2::ZERO, 0.0)
        } else {
            (f_old, c.torque[o])
        };
        if FORCES {
            let a = c.acc[o];
            let mut f = a.f;
            let mut tq = a.tq;
            // non-short-circuit: one predictable branch (glued grains are interleaved)
            if (p.y < r) & fl.bottom_wall & (im > 0.0) {
                let overlap = r - p.y;
                // n = (0, −1) towards the wall, t = (−1, 0); the wall is at rest; the
                // contact point is on the wall, at lever arm z from the centre
                let vn = c.vel[o].y;
                let vt = c.vel[o].x - c.spin[o] * p.y;
                let mut wh = c.whist[o];
                let (fnm, ft) = model.force(&c.wall_pair[o], overlap, vn, vt, &mut wh, dt);
                if KICK_END {
                    c.whist[o] = wh;
                    floor += 1;
                }
                f += DVec2::new(-ft, fnm);
                tq += p.y * ft;
                maxd = maxd.max(overlap);
            } else if KICK_END && c.whist[o] != M::History::default() {
                c.whist[o] = M::History::default();
            }
            fo = f;
            to = tq;
            // the drag path needs the step-start force at the next pass; the plain path only
            // when no step starts here (a fused step uses it right away)
            if E::DRAG || !START_NEXT {
                c.force[o] = f;
                c.torque[o] = tq;
            }
        }
        let a = (fo * im + fl.acc) * mobile;
        let alpha = to * c.inv_inertia[o];
        let mut v = c.vel[o];
        let mut w = c.spin[o];
        let mut x = p;
        if KICK_END {
            if E::DRAG {
                // v(n+1) = v(dt) + (a_{n+1} − a_n) dt/2 (gravity cancels)
                v = c.vel_end[o] + (fo - f_old) * (im * h) * mobile;
            } else {
                v += a * h;
            }
            w += alpha * h;
        }
        if START_NEXT {
            w += alpha * h;
            if E::DRAG {
                let mut v_end = v + a * dt;
                let mut v_mean = v + a * h;
                if im > 0.0 {
                    let flow = ext.flow(
                        GrainRef {
                            index: c.base + o,
                            pos: p,
                            vel: v,
                            radius: r,
                            ext: c.ext[o],
                        },
                        a,
                        dt,
                    );
                    v_end += flow.dv;
                    v_mean += flow.dv_mean;
                    if E::RECORD {
                        c.dva[o] += flow.dv;
                    }
                }
                x = p + v_mean * dt;
                let top = fl.height - r;
                if x.y > top {
                    x.y = 2.0 * top - x.y;
                    v_mean.y = -v_mean.y.abs();
                    v_end.y = -v_end.y.abs();
                    top_hits += 1;
                }
                c.vel_end[o] = v_end;
                v = v_mean;
            } else {
                v += a * h;
                x = p + v * dt;
                let top = fl.height - r;
                if x.y > top {
                    x.y = 2.0 * top - x.y;
                    v.y = -v.y.abs();
                    top_hits += 1;
                }
            }
            // the list stays valid while every grain stays within its allowance
            moved_out |= (x - c.x_ref[o]).length_squared() > c.allow2[o];
        }
        // NaN and ±∞ propagate through this per-grain sum; the flags are OR-ed as integers
        // so no floating-point dependency chain runs across grains
        let sum = (v.x + v.y) + (w + x.x) + x.y;
        bad |= !sum.is_finite();
        c.pos[o] = x;
        c.vel[o] = v;
        c.spin[o] = w;
    }
    res.finite = !bad;
    res.max_overlap = maxd;
    res.floor_contacts = floor;
    res.top_hits = top_hits;
    res.rebuild = moved_out;
    res
}
