//! Crater-analog terrain: a heightfield (slopes, crater rims, bumps), rocks and boulders as
//! colliders, and a friction map of loose and firm patches.

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::rover::{GROUND_GROUP, ROVER_GROUP};

/// A planar ramp: flat up to `start_m` along `azimuth_rad`, then rising at `angle_deg` for
/// `length_m`, then a plateau; both edges are rounded over 1 m so no wheel meets a crease.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// Slope angle, in degrees (15 to 35 in the paper's trials).
    pub angle_deg: f32,
    /// Direction of ascent in the world x-y plane, in rad from +x (0: rising along +x).
    pub azimuth_rad: f32,
    /// Distance from the origin, along the ascent direction, where the slope begins, in m.
    pub start_m: f32,
    /// Horizontal length of the slope, in m.
    pub length_m: f32,
}

/// A crater: a bowl of `depth_m` and `radius_m` with a raised rim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Crater {
    /// Centre in the world x-y plane, in m.
    pub centre_m: [f32; 2],
    /// Radius at the rim crest, in m.
    pub radius_m: f32,
    /// Depth of the floor below the surrounding ground, in m.
    pub depth_m: f32,
    /// Height of the rim crest above the surrounding ground, in m.
    pub rim_height_m: f32,
    /// Width of the outer rim flank (Gaussian fall-off), in m.
    pub rim_width_m: f32,
}

/// A rock or boulder: a sphere sunk into the ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rock {
    /// Position in the world x-y plane, in m.
    pub at_m: [f32; 2],
    /// Sphere radius, in m.
    pub radius_m: f32,
    /// How far it stands out of the ground, in m (at most twice the radius).
    pub protrusion_m: f32,
}

/// A disc of different ground friction (loose soil about 0.3 to 0.5, firm 0.8 to 1.0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionPatch {
    /// Centre in the world x-y plane, in m.
    pub centre_m: [f32; 2],
    /// Radius, in m.
    pub radius_m: f32,
    /// Friction coefficient inside the patch.
    pub friction: f32,
}

/// Everything that makes a terrain; with a seed it fixes the terrain completely. In a
/// scenario file (`[terrain]`) only `size_m` is required; every other key defaults to
/// [`TerrainSpec::flat`]'s value (none of that feature, firm ground).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    /// Side of the square terrain, centred on the origin, in m.
    pub size_m: f32,
    /// Heightfield cell size, in m (0.1).
    #[serde(default = "default_cell_m")]
    pub cell_m: f32,
    /// Ramps, summed.
    #[serde(default)]
    pub ramps: Vec<Ramp>,
    /// Craters, summed.
    #[serde(default)]
    pub craters: Vec<Crater>,
    /// Random smooth bumps: (count per 100 m^2, height standard deviation in m, width in m).
    #[serde(default = "no_bumps")]
    pub bumps: (f32, f32, f32),
    /// Random small rocks: (count per 100 m^2, largest radius in m).
    #[serde(default)]
    pub random_rocks: (f32, f32),
    /// Rocks and boulders placed by hand.
    #[serde(default)]
    pub rocks: Vec<Rock>,
    /// Friction outside every patch (firm ground, 0.9).
    #[serde(default = "firm_ground")]
    pub base_friction: f32,
    /// Friction patches; the last one containing a point wins.
    #[serde(default)]
    pub patches: Vec<FrictionPatch>,
    /// Random loose-soil patches: (count per 100 m^2, largest radius in m); each has a
    /// friction drawn from 0.3 to 0.5 and lies under the hand-placed patches.
    #[serde(default)]
    pub random_patches: (f32, f32),
}

fn default_cell_m() -> f32 {
    TerrainSpec::flat(1.0).cell_m
}

fn no_bumps() -> (f32, f32, f32) {
    TerrainSpec::flat(1.0).bumps
}

fn firm_ground() -> f32 {
    TerrainSpec::flat(1.0).base_friction
}

impl TerrainSpec {
    /// Firm flat ground of `size_m`, no bumps, no rocks.
    pub fn flat(size_m: f32) -> TerrainSpec {
        TerrainSpec {
            size_m,
            cell_m: 0.1,
            ramps: Vec::new(),
            craters: Vec::new(),
            bumps: (0.0, 0.0, 1.0),
            random_rocks: (0.0, 0.0),
            rocks: Vec::new(),
            base_friction: 0.9,
            patches: Vec::new(),
            random_patches: (0.0, 0.0),
        }
    }
}

/// A terrain built from a spec and a seed: heights on a grid, rocks, friction map.
#[derive(Debug, Clone)]
pub struct Terrain {
    spec: TerrainSpec,
    n: usize,
    heights: Vec<f32>,
    rocks: Vec<Rock>,
    patches: Vec<FrictionPatch>,
}

fn smooth_ramp(u: f32, b: f32) -> f32 {
    // Integral of a gradient rising linearly from 0 to 1 over [0, b].
    if u <= 0.0 {
        0.0
    } else if u < b {
        u * u / (2.0 * b)
    } else {
        u - 0.5 * b
    }
}

impl Terrain {
    /// Builds the heightfield and places the rocks; deterministic for `seed`.
    pub fn generate(spec: &TerrainSpec, seed: u64) -> Terrain {
        let n = (spec.size_m / spec.cell_m).round() as usize + 1;
        let half = 0.5 * spec.size_m;
        let coord = |k: usize| -half + k as f32 * spec.cell_m;
        let mut heights = vec![0.0f32; n * n];
        const FILLET_M: f32 = 1.0;
        for iy in 0..n {
            for ix in 0..n {
                let (x, y) = (coord(ix), coord(iy));
                let mut h = 0.0;
                for r in &spec.ramps {
                    let s = x * r.azimuth_rad.cos() + y * r.azimuth_rad.sin();
                    let t = r.angle_deg.to_radians().tan();
                    let lo = r.start_m - 0.5 * FILLET_M;
                    let hi = r.start_m + r.length_m - 0.5 * FILLET_M;
                    h += t * (smooth_ramp(s - lo, FILLET_M) - smooth_ramp(s - hi, FILLET_M));
                }
                for c in &spec.craters {
                    let d = ((x - c.centre_m[0]).powi(2) + (y - c.centre_m[1]).powi(2)).sqrt();
                    h += if d < c.radius_m {
                        let q = d / c.radius_m;
                        -c.depth_m + (c.depth_m + c.rim_height_m) * q * q
                    } else {
                        c.rim_height_m * (-((d - c.radius_m) / c.rim_width_m).powi(2)).exp()
                    };
                }
                heights[iy * n + ix] = h;
            }
        }
        let mut rng = Rng::new(seed, "terrain");
        let area_100 = spec.size_m * spec.size_m / 100.0;
        let (density, sigma_h, width) = spec.bumps;
        let bumps = (density * area_100).round() as usize;
        for _ in 0..bumps {
            let bx = rng.range(-half as f64, half as f64) as f32;
            let by = rng.range(-half as f64, half as f64) as f32;
            let amp = sigma_h * rng.normal() as f32;
            let w = width * rng.range(0.5, 1.5) as f32;
            let reach = (3.0 * w / spec.cell_m).ceil() as isize;
            let cx = ((bx + half) / spec.cell_m).round() as isize;
            let cy = ((by + half) / spec.cell_m).round() as isize;
            for iy in (cy - reach).max(0)..(cy + reach + 1).min(n as isize) {
                for ix in (cx - reach).max(0)..(cx + reach + 1).min(n as isize) {
                    let (x, y) = (coord(ix as usize), coord(iy as usize));
                    let d2 = (x - bx).powi(2) + (y - by).powi(2);
                    heights[iy as usize * n + ix as usize] += amp * (-d2 / (2.0 * w * w)).exp();
                }
            }
        }
        let mut rocks = spec.rocks.clone();
        let (rock_density, max_radius) = spec.random_rocks;
        let count = (rock_density * area_100).round() as usize;
        for _ in 0..count {
            let radius = rng.range(0.3 * max_radius as f64, max_radius as f64) as f32;
            rocks.push(Rock {
                at_m: [
                    rng.range(-half as f64 + 1.0, half as f64 - 1.0) as f32,
                    rng.range(-half as f64 + 1.0, half as f64 - 1.0) as f32,
                ],
                radius_m: radius,
                protrusion_m: radius * rng.range(0.5, 1.0) as f32,
            });
        }
        let (patch_density, max_patch_radius) = spec.random_patches;
        let mut patches = Vec::new();
        for _ in 0..(patch_density * area_100).round() as usize {
            patches.push(FrictionPatch {
                centre_m: [
                    rng.range(-half as f64, half as f64) as f32,
                    rng.range(-half as f64, half as f64) as f32,
                ],
                radius_m: rng.range(0.3 * max_patch_radius as f64, max_patch_radius as f64) as f32,
                friction: rng.range(0.3, 0.5) as f32,
            });
        }
        patches.extend(spec.patches.iter().cloned());
        Terrain {
            spec: spec.clone(),
            n,
            heights,
            rocks,
            patches,
        }
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &TerrainSpec {
        &self.spec
    }

    /// Ground height at a world point (bilinear in the grid; rocks not included), in m.
    pub fn height_at(&self, x: f32, y: f32) -> f32 {
        let half = 0.5 * self.spec.size_m;
        let fx = ((x + half) / self.spec.cell_m).clamp(0.0, (self.n - 1) as f32);
        let fy = ((y + half) / self.spec.cell_m).clamp(0.0, (self.n - 1) as f32);
        let (ix, iy) = ((fx as usize).min(self.n - 2), (fy as usize).min(self.n - 2));
        let (tx, ty) = (fx - ix as f32, fy - iy as f32);
        let h = |i: usize, j: usize| self.heights[j * self.n + i];
        let a = h(ix, iy) * (1.0 - tx) + h(ix + 1, iy) * tx;
        let b = h(ix, iy + 1) * (1.0 - tx) + h(ix + 1, iy + 1) * tx;
        a * (1.0 - ty) + b * ty
    }

    /// Upward unit normal of the ground at a world point (central differences).
    pub fn normal_at(&self, x: f32, y: f32) -> Vector {
        let d = self.spec.cell_m;
        let gx = (self.height_at(x + d, y) - self.height_at(x - d, y)) / (2.0 * d);
        let gy = (self.height_at(x, y + d) - self.height_at(x, y - d)) / (2.0 * d);
        Vector::new(-gx, -gy, 1.0).normalize()
    }

    /// Ground friction coefficient at a world point.
    pub fn friction_at(&self, x: f32, y: f32) -> f32 {
        let mut f = self.spec.base_friction;
        for p in &self.patches {
            let d2 = (x - p.centre_m[0]).powi(2) + (y - p.centre_m[1]).powi(2);
            if d2 <= p.radius_m * p.radius_m {
                f = p.friction;
            }
        }
        f
    }

    /// Every friction patch, random ones first, then those placed by hand.
    pub fn patches(&self) -> &[FrictionPatch] {
        &self.patches
    }

    /// Every rock and boulder, placed by hand or at random.
    pub fn rocks(&self) -> &[Rock] {
        &self.rocks
    }

    /// Inserts the ground (heightfield and rocks) into `world` as fixed colliders whose
    /// contacts go through the friction map ([`Terrain::friction_at`]).
    pub(crate) fn insert(&self, world: &mut PhysicsWorld) {
        let groups = InteractionGroups::new(GROUND_GROUP, ROVER_GROUP, InteractionTestMode::And);
        // parry's heightfield: rows along its local z, columns along x, heights along y.
        // Rotating it +90 deg about x maps local y to world z and local z to world -y, so row
        // i holds world y = (0.5 - i / (n - 1)) * size.
        let n = self.n;
        let heights = Array2::from_fn(n, n, |i, j| self.heights[(n - 1 - i) * n + j]);
        let rotation = Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2);
        let hf = ColliderBuilder::heightfield(
            heights,
            Vector::new(self.spec.size_m, 1.0, self.spec.size_m),
        )
        .position(Pose::from_rotation(rotation))
        .friction(self.spec.base_friction)
        .collision_groups(groups)
        .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
        world.insert_collider(hf, None);
        for r in &self.rocks {
            let z = self.height_at(r.at_m[0], r.at_m[1]) + r.protrusion_m - r.radius_m;
            let c = ColliderBuilder::ball(r.radius_m)
                .translation(Vector::new(r.at_m[0], r.at_m[1], z))
                .friction(self.friction_at(r.at_m[0], r.at_m[1]))
                .collision_groups(groups)
                .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
            world.insert_collider(c, None);
        }
    }
}

/// Sets each ground contact's friction from the terrain's friction map at the contact point.
pub(crate) struct FrictionHooks<'a> {
    pub terrain: &'a Terrain,
}

impl PhysicsHooks for FrictionHooks<'_> {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        if let Some(m) = context.rigid_mut()
            && let Some(c) = m.solver_contacts.first()
        {
            // Anchors are world-space inside the hook; the ground's map replaces the
            // combined coefficient, so patches mean what they say.
            let p = c.anchor1;
            *m.friction = self.terrain.friction_at(p.x, p.y);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_has_its_angle_between_the_fillets() {
        let mut spec = TerrainSpec::flat(20.0);
        spec.ramps.push(Ramp {
            angle_deg: 25.0,
            azimuth_rad: 0.0,
            start_m: 0.0,
            length_m: 6.0,
        });
        let t = Terrain::generate(&spec, 1);
        let slope = (t.height_at(3.5, 0.0) - t.height_at(2.5, 0.0))
            .atan()
            .to_degrees();
        assert!((slope - 25.0).abs() < 0.2, "{slope}");
        assert!(t.height_at(-5.0, 3.0).abs() < 1e-6);
        let n = t.normal_at(3.0, 0.0);
        assert!((n.z.acos().to_degrees() - 25.0).abs() < 0.3);
    }

    #[test]
    fn friction_patches_override_the_base() {
        let mut spec = TerrainSpec::flat(10.0);
        spec.patches.push(FrictionPatch {
            centre_m: [1.0, 1.0],
            radius_m: 1.0,
            friction: 0.35,
        });
        let t = Terrain::generate(&spec, 1);
        assert_eq!(t.friction_at(1.5, 1.0), 0.35);
        assert_eq!(t.friction_at(-1.0, 1.0), 0.9);
    }

    #[test]
    fn random_patches_are_loose_soil() {
        let mut spec = TerrainSpec::flat(20.0);
        spec.random_patches = (2.0, 1.5);
        let t = Terrain::generate(&spec, 5);
        assert_eq!(t.patches().len(), 8);
        for p in t.patches() {
            assert!((0.3..0.5).contains(&p.friction));
            assert!(t.friction_at(p.centre_m[0], p.centre_m[1]) <= 0.5);
        }
    }

    #[test]
    fn same_seed_same_terrain() {
        let mut spec = TerrainSpec::flat(10.0);
        spec.bumps = (5.0, 0.05, 0.5);
        spec.random_rocks = (2.0, 0.1);
        spec.random_patches = (2.0, 1.0);
        let a = Terrain::generate(&spec, 3);
        let b = Terrain::generate(&spec, 3);
        assert_eq!(a.heights, b.heights);
        assert_eq!(a.rocks, b.rocks);
        assert_eq!(a.patches, b.patches);
        assert_ne!(Terrain::generate(&spec, 4).heights, a.heights);
    }
}
