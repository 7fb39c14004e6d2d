//! Platform profiles of the paper's team (reusing [`behaviors::team::Platform`]): speed per
//! terrain class, footprint, and the sensors each carries.

use behaviors::team::{Capability, Platform};

use crate::world::TerrainClass;

/// A spinning 3D LiDAR (also the source of the 2D scan: its horizontal beam plane).
#[derive(Debug, Clone, PartialEq)]
pub struct LidarSpec {
    /// Number of beams (rings).
    pub channels: usize,
    /// Lowest and highest beam elevation, degrees.
    pub elevation_deg: (f64, f64),
    /// Azimuth samples per revolution.
    pub azimuth_samples: usize,
    /// Maximum range, metres.
    pub max_range: f64,
    /// Minimum range, metres (returns closer are dropped).
    pub min_range: f64,
    /// Range noise, standard deviation, metres.
    pub range_sigma: f64,
    /// Probability that a return is lost.
    pub dropout: f64,
    /// Scans per second.
    pub rate_hz: f64,
    /// Mounting height above the base frame, metres.
    pub height: f64,
    /// Beams of the 2D scan per revolution.
    pub scan_beams: usize,
}

/// A forward RGB-D camera: detections of objects in view, plus colour and depth images.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSpec {
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
    /// Image width and height, pixels (the images are small: they are rendered by ray casting).
    pub size: (u32, u32),
    /// Objects farther than this are not detected, metres.
    pub max_range: f64,
    /// Frames per second.
    pub rate_hz: f64,
    /// Mounting height above the base frame, metres.
    pub height: f64,
    /// Probability of missing a visible object at zero range (grows with range).
    pub miss_rate: f64,
    /// Expected false positives per frame.
    pub false_positive_rate: f64,
    /// Position noise of detections: standard deviation at 1 m, growing linearly, metres.
    pub position_sigma: f64,
}

/// The UAV's downward camera: label images rendered from the terrain raster.
#[derive(Debug, Clone, PartialEq)]
pub struct OverheadSpec {
    /// Field of view (square), degrees.
    pub fov_deg: f64,
    /// Image side, pixels.
    pub size: u32,
    /// Frames per second.
    pub rate_hz: f64,
}

/// Odometry error model: a per-run scale error and yaw-rate bias drawn from these standard
/// deviations, plus white noise on each step's velocities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomDrift {
    /// Standard deviation of the speed scale error (0.01 = 1 %).
    pub scale_sigma: f64,
    /// Standard deviation of the yaw-rate bias, rad/s.
    pub yaw_bias_sigma: f64,
    /// Per-step speed noise, m/s.
    pub speed_noise: f64,
    /// Per-step yaw-rate noise, rad/s.
    pub yaw_rate_noise: f64,
}

impl OdomDrift {
    /// Perfect odometry.
    pub const NONE: OdomDrift = OdomDrift {
        scale_sigma: 0.0,
        yaw_bias_sigma: 0.0,
        speed_noise: 0.0,
        yaw_rate_noise: 0.0,
    };

    /// Every term multiplied by `k` (0 gives perfect odometry).
    pub fn scaled(self, k: f64) -> OdomDrift {
        OdomDrift {
            scale_sigma: self.scale_sigma * k,
            yaw_bias_sigma: self.yaw_bias_sigma * k,
            speed_noise: self.speed_noise * k,
            yaw_rate_noise: self.yaw_rate_noise * k,
        }
    }
}

/// Everything the simulator needs to know about a platform.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The team platform.
    pub platform: Platform,
    /// Its capabilities (from [`Platform::default_capabilities`]).
    pub capabilities: Vec<Capability>,
    /// Footprint radius, metres (collision and planning).
    pub radius: f64,
    /// Top speed on the best terrain, m/s ([`Platform::nominal_speed`]).
    pub max_speed: f64,
    /// Top yaw rate, rad/s.
    pub max_yaw_rate: f64,
    /// Flight altitude above ground, metres (0 for ground robots).
    pub altitude: f64,
    /// 3D LiDAR, if carried.
    pub lidar: Option<LidarSpec>,
    /// RGB-D camera, if carried.
    pub camera: Option<CameraSpec>,
    /// Overhead camera, if carried.
    pub overhead: Option<OverheadSpec>,
    /// Odometry error model.
    pub drift: OdomDrift,
}

impl Profile {
    /// The default profile of `platform` (Warthog: a fast rough-terrain Husky with a camera).
    pub fn of(platform: Platform) -> Profile {
        let capabilities = platform.default_capabilities();
        let lidar = capabilities
            .contains(&Capability::Lidar)
            .then(|| LidarSpec {
                channels: 16,
                elevation_deg: (-15.0, 15.0),
                azimuth_samples: 512,
                max_range: 40.0,
                min_range: 0.5,
                range_sigma: 0.02,
                dropout: 0.01,
                rate_hz: 10.0,
                height: if platform == Platform::Husky {
                    0.7
                } else {
                    0.5
                },
                scan_beams: 720,
            });
        let camera = capabilities
            .contains(&Capability::Camera)
            .then(|| CameraSpec {
                hfov_deg: 70.0,
                size: (80, 60),
                max_range: 15.0,
                rate_hz: 5.0,
                height: if platform == Platform::Spot { 0.6 } else { 0.4 },
                miss_rate: 0.05,
                false_positive_rate: 0.03,
                position_sigma: 0.03,
            });
        let overhead = capabilities
            .contains(&Capability::OverheadCamera)
            .then_some(OverheadSpec {
                fov_deg: 90.0,
                size: 120,
                rate_hz: 1.0,
            });
        let (radius, drift) = match platform {
            Platform::Jackal => (0.3, wheel_drift(1.0)),
            Platform::Husky => (0.5, wheel_drift(1.0)),
            Platform::Warthog => (0.8, wheel_drift(1.5)),
            // Legged odometry drifts more.
            Platform::Spot => (0.45, wheel_drift(2.0)),
            // GPS-aided: small, unbiased.
            Platform::Uav => (
                0.5,
                OdomDrift {
                    scale_sigma: 0.0,
                    yaw_bias_sigma: 0.0,
                    speed_noise: 0.05,
                    yaw_rate_noise: 0.005,
                },
            ),
        };
        Profile {
            max_speed: platform.nominal_speed(),
            max_yaw_rate: if platform == Platform::Uav { 1.0 } else { 1.2 },
            altitude: if platform == Platform::Uav { 30.0 } else { 0.0 },
            platform,
            capabilities,
            radius,
            lidar,
            camera,
            overhead,
            drift,
        }
    }

    /// `true` for platforms that fly (and ignore terrain and obstacles).
    pub fn flies(&self) -> bool {
        self.capabilities.contains(&Capability::Fly)
    }

    /// Speed factor on a terrain class (times [`Profile::max_speed`]); `None` where the
    /// platform cannot go.
    pub fn speed_factor(&self, class: TerrainClass) -> Option<f64> {
        if self.flies() {
            return Some(1.0);
        }
        let rough = self.capabilities.contains(&Capability::RoughTerrain);
        match class {
            TerrainClass::Road | TerrainClass::Sidewalk => Some(1.0),
            TerrainClass::Grass => Some(if rough { 0.9 } else { 0.7 }),
            TerrainClass::Rough if rough => Some(if self.platform == Platform::Spot {
                0.7
            } else {
                0.6
            }),
            TerrainClass::Rough | TerrainClass::Building | TerrainClass::Water => None,
        }
    }

    /// Top speed on `class`, m/s (0 where it cannot go).
    pub fn speed_on(&self, class: TerrainClass) -> f64 {
        self.speed_factor(class).map_or(0.0, |f| f * self.max_speed)
    }

    /// `true` where the platform can drive.
    pub fn traversable(&self, class: TerrainClass) -> bool {
        self.speed_factor(class).is_some()
    }
}

fn wheel_drift(k: f64) -> OdomDrift {
    OdomDrift {
        scale_sigma: 0.005 * k,
        yaw_bias_sigma: 0.0005 * k,
        speed_noise: 0.02 * k,
        yaw_rate_noise: 0.01 * k,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn team_profiles_follow_the_paper() {
        let j = Profile::of(Platform::Jackal);
        assert!(j.lidar.is_some() && j.camera.is_some());
        assert!(!j.traversable(TerrainClass::Rough));
        let h = Profile::of(Platform::Husky);
        assert!(h.lidar.is_some() && h.camera.is_none());
        assert!(h.traversable(TerrainClass::Rough) && h.max_speed < j.max_speed);
        let s = Profile::of(Platform::Spot);
        assert!(s.lidar.is_none() && s.camera.is_some() && s.max_speed > j.max_speed);
        let u = Profile::of(Platform::Uav);
        assert!(u.flies() && u.overhead.is_some() && u.altitude == 30.0);
        assert!(u.traversable(TerrainClass::Building));
    }
}
