//! The badger-claw cutting edge (`docs/physics.md#tool-geometry`) and its mapping onto the shank.

use nalgebra::Vector2;

/// A point in the side (x–z) plane, metres.
pub type P2 = Vector2<f64>;

/// Coefficients of the claw's inner contour in image pixels, constant term first:
/// `y = 2.542e-8 x^4 − 2.062e-5 x^3 + 0.006793 x^2 − 0.3758 x + 27.1` (Xu et al. 2025).
pub const CLAW_COEFFICIENTS: [f64; 5] = [27.1, -0.3758, 0.006793, -2.062e-5, 2.542e-8];

/// The claw polynomial at pixel `x`.
pub fn claw_y(x: f64) -> f64 {
    CLAW_COEFFICIENTS
        .iter()
        .rev()
        .fold(0.0, |acc, c| acc * x + c)
}

/// Maps the claw curve onto the leading edge.
///
/// The mapping, exactly: let `c(p) = (p, claw_y(p))` for pixel `p`, `c0 = c(px_range[0])`,
/// `c1 = c(px_range[1])`, chord `q = c1 − c0`. Each claw point is written in chord coordinates
/// `t = (c − c0)·q / |q|²` (0 at `c0`, 1 at `c1`) and `h = (q × (c − c0)) / |q|` (its distance
/// from the chord in pixels, positive on the claw's concave side). On the tool, `foot` (where
/// the leading edge meets the tine) and `top` (the edge's top end, above the soil surface) are
/// the images of `c0` and `c1`; with `k = |top − foot| / |q|` metres per pixel and `m` the unit
/// normal of the chord `top − foot` that points rearward (−x), the edge point is
/// `foot + t·(top − foot) + edge_scale·k·h·m`.
/// So at `edge_scale = 1` the edge is the claw contour scaled uniformly (a similarity), its
/// bulge set into the shank (the lower shank becomes narrower); `edge_scale` stretches the bulge
/// normal to the chord while the two ends stay put.
#[derive(Debug, Clone, Copy)]
pub struct ClawMap {
    foot: P2,
    top: P2,
    px: [f64; 2],
    scale: f64,
}

impl ClawMap {
    /// The map from pixel `px[0]` at `foot` to pixel `px[1]` at `top`, bulge times `scale`.
    pub fn new(foot: P2, top: P2, px: [f64; 2], scale: f64) -> Self {
        Self {
            foot,
            top,
            px,
            scale,
        }
    }

    /// Chord coordinates `(t, h_px)` of pixel `p` (see the type's doc).
    pub fn chord_coordinates(&self, p: f64) -> (f64, f64) {
        let c0 = P2::new(self.px[0], claw_y(self.px[0]));
        let c1 = P2::new(self.px[1], claw_y(self.px[1]));
        let q = c1 - c0;
        let r = P2::new(p, claw_y(p)) - c0;
        let t = r.dot(&q) / q.norm_squared();
        // Sign chosen so that h > 0 on the concave side whichever way px_range runs.
        let sign = if self.px[1] >= self.px[0] { 1.0 } else { -1.0 };
        let h = sign * (r.x * q.y - r.y * q.x) / q.norm();
        (t, h)
    }

    /// Metres per pixel.
    pub fn metres_per_px(&self) -> f64 {
        let c0 = P2::new(self.px[0], claw_y(self.px[0]));
        let c1 = P2::new(self.px[1], claw_y(self.px[1]));
        (self.top - self.foot).norm() / (c1 - c0).norm()
    }

    /// Unit rearward normal of the tool-side chord.
    pub fn rear_normal(&self) -> P2 {
        let e = (self.top - self.foot).normalize();
        let m = P2::new(-e.y, e.x);
        if m.x <= 0.0 { m } else { -m }
    }

    /// The edge point for parameter `u` in [0, 1] (pixel `px[0] + u·(px[1] − px[0])`).
    pub fn point(&self, u: f64) -> P2 {
        let p = self.px[0] + u * (self.px[1] - self.px[0]);
        let (t, h) = self.chord_coordinates(p);
        self.foot
            + t * (self.top - self.foot)
            + self.scale * self.metres_per_px() * h * self.rear_normal()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomial_matches_spec_values() {
        assert!((claw_y(0.0) - 27.1).abs() < 1e-12);
        let x: f64 = 200.0;
        let direct =
            2.542e-8 * x.powi(4) - 2.062e-5 * x.powi(3) + 0.006793 * x * x - 0.3758 * x + 27.1;
        assert!((claw_y(x) - direct).abs() < 1e-9);
    }

    #[test]
    fn map_keeps_the_ends_and_bulges_rearward() {
        let m = ClawMap::new(P2::new(0.1, -0.3), P2::new(0.0, 0.05), [0.0, 400.0], 1.0);
        assert!((m.point(0.0) - P2::new(0.1, -0.3)).norm() < 1e-12);
        assert!((m.point(1.0) - P2::new(0.0, 0.05)).norm() < 1e-12);
        let mid = m.point(0.5);
        let chord_mid = P2::new(0.05, -0.125);
        assert!(
            mid.x < chord_mid.x - 0.01,
            "bulge must point rearward: {mid:?}"
        );
    }
}
