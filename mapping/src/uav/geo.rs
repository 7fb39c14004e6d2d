//! Georegistration: a local ENU frame about a geodetic origin (WGS84), camera poses in it
//! from GPS (NavSatFix) and attitude (Imu orientation), pinhole intrinsics from CameraInfo,
//! and pixel → ground point on flat ground for a nadir or oblique camera.
//!
//! Frames: `enu` (x east, y north, z up, metres, about [`EnuOrigin`]); `body` (FLU: x
//! forward, y left, z up; the Imu orientation is `enu_from_body`); `camera` (optical: x right,
//! y down, z along the view). Pixels: `(u, v)` continuous, `(0, 0)` the top-left corner of
//! the top-left pixel, so pixel `(c, r)` has its centre at `(c + 0.5, r + 0.5)`.

use bags::{CameraInfo, Imu, NavSatFix, Quaternion};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::{Result, UavError, bad};

const WGS84_A: f64 = 6_378_137.0;
const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// Default limit on the horizontal distance of a pose from the ENU origin (metres).
pub const DEFAULT_MAX_RANGE_M: f64 = 20_000.0;

/// The geodetic origin of a local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub alt_m: f64,
}

fn ecef_from_geodetic(lat_deg: f64, lon_deg: f64, alt: f64) -> Vector3<f64> {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (lat, lon) = (lat_deg.to_radians(), lon_deg.to_radians());
    let n = WGS84_A / (1.0 - e2 * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + alt) * lat.cos() * lon.cos(),
        (n + alt) * lat.cos() * lon.sin(),
        (n * (1.0 - e2) + alt) * lat.sin(),
    )
}

fn geodetic_from_ecef(p: &Vector3<f64>) -> (f64, f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let lon = p.y.atan2(p.x);
    let r = (p.x * p.x + p.y * p.y).sqrt();
    let mut lat = p.z.atan2(r * (1.0 - e2));
    let mut alt = 0.0;
    for _ in 0..8 {
        let n = WGS84_A / (1.0 - e2 * lat.sin().powi(2)).sqrt();
        alt = r / lat.cos() - n;
        lat = p.z.atan2(r * (1.0 - e2 * n / (n + alt)));
    }
    (lat.to_degrees(), lon.to_degrees(), alt)
}

impl EnuOrigin {
    /// An origin; latitude in [-90, 90], longitude in [-180, 180], all finite.
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Result<Self> {
        if !(lat_deg.is_finite() && lon_deg.is_finite() && alt_m.is_finite())
            || lat_deg.abs() > 90.0
            || lon_deg.abs() > 180.0
        {
            return Err(bad(
                "ENU origin",
                format!("latitude {lat_deg}, longitude {lon_deg}, altitude {alt_m} out of range"),
            ));
        }
        Ok(EnuOrigin {
            lat_deg,
            lon_deg,
            alt_m,
        })
    }

    fn ecef_from_enu_rotation(&self) -> Matrix3<f64> {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl, so, co) = (lat.sin(), lat.cos(), lon.sin(), lon.cos());
        // Columns: east, north, up in ECEF.
        Matrix3::new(-so, -sl * co, cl * co, co, -sl * so, cl * so, 0.0, cl, sl)
    }

    /// ENU position (metres) of a geodetic point.
    pub fn enu_from_geodetic(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
        let d = ecef_from_geodetic(lat_deg, lon_deg, alt_m)
            - ecef_from_geodetic(self.lat_deg, self.lon_deg, self.alt_m);
        self.ecef_from_enu_rotation().transpose() * d
    }

    /// Geodetic point `(lat°, lon°, alt m)` of an ENU position.
    pub fn geodetic_from_enu(&self, enu: &Vector3<f64>) -> (f64, f64, f64) {
        let p = ecef_from_geodetic(self.lat_deg, self.lon_deg, self.alt_m)
            + self.ecef_from_enu_rotation() * enu;
        geodetic_from_ecef(&p)
    }
}

/// Pinhole intrinsics of a rectified image, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image columns.
    pub width: u32,
    /// Image rows.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels (continuous coordinates).
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// A camera of `width`×`height` pixels with horizontal field of view `hfov_deg`, square
    /// pixels and the principal point at the centre.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Result<Self> {
        if width == 0 || height == 0 || !(hfov_deg > 0.0 && hfov_deg < 179.0) {
            return Err(bad(
                "virtual camera",
                format!(
                    "{width}×{height} pixels, horizontal FOV {hfov_deg}° (need > 0 and < 179°)"
                ),
            ));
        }
        let f = width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Ok(Intrinsics {
            width,
            height,
            fx: f,
            fy: f,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
        })
    }

    /// From a CameraInfo: `K` for undistorted images, the rectified projection `P` when
    /// distortion coefficients are given (the image must then be the rectified one).
    pub fn from_camera_info(info: &CameraInfo) -> Result<Self> {
        let what = format!("CameraInfo (frame {:?})", info.header.frame_id);
        if info.width == 0 || info.height == 0 {
            return Err(bad(
                what,
                format!("image size {}×{}", info.width, info.height),
            ));
        }
        let distorted = info.d.iter().any(|&d| d != 0.0);
        let (fx, fy, cx, cy) = if distorted {
            (info.p[0], info.p[5], info.p[2], info.p[6])
        } else {
            (info.k[0], info.k[4], info.k[2], info.k[5])
        };
        let source = if distorted { "P" } else { "K" };
        if !(fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite()) {
            return Err(bad(
                what,
                format!("focal lengths fx={fx}, fy={fy} from {source} must be positive"),
            ));
        }
        // ROS principal points are in pixel-centre coordinates: shift to corner coordinates.
        Ok(Intrinsics {
            width: info.width,
            height: info.height,
            fx,
            fy,
            cx: cx + 0.5,
            cy: cy + 0.5,
        })
    }

    /// Metres per pixel at nadir from `altitude_m` (mean of x and y).
    pub fn ground_sample_distance(&self, altitude_m: f64) -> f64 {
        altitude_m * 0.5 * (1.0 / self.fx + 1.0 / self.fy)
    }
}

/// A camera pose in ENU: `enu_from_camera` rotation and the camera centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Rotation taking camera-frame vectors to ENU.
    pub enu_from_camera: Rotation3<f64>,
    /// Camera centre in ENU, metres.
    pub position_enu: Vector3<f64>,
}

/// `body_from_camera` for a camera looking straight down with the image top towards the
/// body's front (camera x = body right, camera y = body back, camera z = body down).
pub fn body_from_camera_nadir() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, -1.0, 0.0, //
        -1.0, 0.0, 0.0, //
        0.0, 0.0, -1.0,
    ))
}

impl CameraPose {
    /// A nadir camera at `position_enu` whose image top points along `yaw_rad` (from east,
    /// counter-clockwise): the body level, heading `yaw_rad`, camera mounted by
    /// [`body_from_camera_nadir`].
    pub fn nadir(position_enu: Vector3<f64>, yaw_rad: f64) -> Self {
        let enu_from_body = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad);
        CameraPose {
            enu_from_camera: enu_from_body * body_from_camera_nadir(),
            position_enu,
        }
    }

    /// The pose from a GPS fix and an attitude (`enu_from_body`, e.g. the Imu orientation)
    /// with the camera mounted by `body_from_camera`. Errors: no fix (status −1), non-finite
    /// coordinates, a non-unit quaternion, or a fix more than `max_range_m` from the origin.
    pub fn from_fix(
        origin: &EnuOrigin,
        fix: &NavSatFix,
        enu_from_body: &UnitQuaternion<f64>,
        body_from_camera: &Rotation3<f64>,
        max_range_m: f64,
    ) -> Result<Self> {
        let what = format!("fix at {:.3} s", fix.header.stamp.seconds());
        if fix.status < 0 {
            return Err(UavError::MissingGps {
                what,
                problem: format!("NavSatFix status {} (no fix)", fix.status),
            });
        }
        if !(fix.latitude.is_finite() && fix.longitude.is_finite() && fix.altitude.is_finite())
            || fix.latitude.abs() > 90.0
            || fix.longitude.abs() > 180.0
        {
            return Err(UavError::MissingGps {
                what,
                problem: format!(
                    "latitude {}, longitude {}, altitude {} are not a position",
                    fix.latitude, fix.longitude, fix.altitude
                ),
            });
        }
        let position_enu = origin.enu_from_geodetic(fix.latitude, fix.longitude, fix.altitude);
        check_range(&what, &position_enu, max_range_m)?;
        Ok(CameraPose {
            enu_from_camera: enu_from_body.to_rotation_matrix() * body_from_camera,
            position_enu,
        })
    }
}

/// Errors when `p` is more than `max_range_m` (horizontally) from the origin.
pub fn check_range(what: &str, p: &Vector3<f64>, max_range_m: f64) -> Result<()> {
    let d = p.xy().norm();
    if d.is_nan() || d > max_range_m {
        return Err(UavError::FarFromOrigin {
            what: what.to_string(),
            distance_m: d,
            limit_m: max_range_m,
        });
    }
    Ok(())
}

/// The Imu orientation as a unit quaternion (`enu_from_body`); errors when it is not close to
/// unit length (e.g. all zeros) or marked absent (orientation covariance[0] = −1).
pub fn enu_from_body_of(imu: &Imu) -> Result<UnitQuaternion<f64>> {
    let what = format!("Imu at {:.3} s", imu.header.stamp.seconds());
    if imu.orientation_covariance[0] == -1.0 {
        return Err(bad(what, "orientation marked absent (covariance[0] = -1)"));
    }
    enu_from_body_quaternion(&what, &imu.orientation)
}

/// Any ROS orientation (Imu, Odometry or PoseStamped pose in an ENU frame) as a unit
/// quaternion; errors when it is not close to unit length.
pub fn enu_from_body_quaternion(what: &str, q: &Quaternion) -> Result<UnitQuaternion<f64>> {
    let raw = nalgebra::Quaternion::new(q.w, q.x, q.y, q.z);
    let n = raw.norm();
    if !(n.is_finite() && (n - 1.0).abs() < 0.05) {
        return Err(bad(
            what,
            format!(
                "orientation ({}, {}, {}, {}) is not a unit quaternion",
                q.x, q.y, q.z, q.w
            ),
        ));
    }
    Ok(UnitQuaternion::from_quaternion(raw))
}

/// The attitude at `stamp_s`: slerp between the two samples around it (`(stamp_s, q)` in
/// time order), or the nearest within `max_gap_s`.
pub fn attitude_at(
    attitudes: &[(f64, UnitQuaternion<f64>)],
    stamp_s: f64,
    max_gap_s: f64,
) -> Result<UnitQuaternion<f64>> {
    let what = format!("attitude for image at {stamp_s:.3} s");
    let after = attitudes.partition_point(|(t, _)| *t < stamp_s);
    if after > 0 && after < attitudes.len() {
        let ((t0, q0), (t1, q1)) = (attitudes[after - 1], attitudes[after]);
        if t1 - t0 <= 2.0 * max_gap_s {
            let a = if t1 > t0 {
                (stamp_s - t0) / (t1 - t0)
            } else {
                0.0
            };
            return Ok(q0.slerp(&q1, a));
        }
    }
    let nearest = attitudes
        .iter()
        .min_by(|a, b| (a.0 - stamp_s).abs().total_cmp(&(b.0 - stamp_s).abs()))
        .ok_or_else(|| bad(&what, "no attitude samples"))?;
    if (nearest.0 - stamp_s).abs() > max_gap_s {
        return Err(bad(
            &what,
            format!(
                "the nearest sample is {:.3} s away (limit {max_gap_s} s)",
                (nearest.0 - stamp_s).abs()
            ),
        ));
    }
    Ok(nearest.1)
}

/// Everything a bag gives for one image, composed: the fix and attitude at the image stamp,
/// the camera mount, the intrinsics and the ground height → its [`Georegistration`].
#[allow(clippy::too_many_arguments)]
pub fn georegister_at(
    origin: &EnuOrigin,
    fixes: &[(f64, NavSatFix)],
    attitudes: &[(f64, UnitQuaternion<f64>)],
    stamp_s: f64,
    intrinsics: Intrinsics,
    body_from_camera: &Rotation3<f64>,
    ground_z: f64,
    max_gap_s: f64,
    max_range_m: f64,
) -> Result<Georegistration> {
    let fix = fix_at(fixes, stamp_s, max_gap_s)?;
    let attitude = attitude_at(attitudes, stamp_s, max_gap_s)?;
    let pose = CameraPose::from_fix(origin, &fix, &attitude, body_from_camera, max_range_m)?;
    Ok(Georegistration {
        intrinsics,
        pose,
        ground_z,
    })
}

/// Picks the fix for an image stamp: linear interpolation between the two fixes around it,
/// or the nearest valid fix within `max_gap_s`. `fixes` are `(stamp_s, fix)` in time order;
/// fixes with status −1 are skipped.
pub fn fix_at(fixes: &[(f64, NavSatFix)], stamp_s: f64, max_gap_s: f64) -> Result<NavSatFix> {
    let valid: Vec<&(f64, NavSatFix)> = fixes
        .iter()
        .filter(|(_, f)| f.status >= 0 && f.latitude.is_finite() && f.longitude.is_finite())
        .collect();
    let what = format!("image at {stamp_s:.3} s");
    if valid.is_empty() {
        return Err(UavError::MissingGps {
            what,
            problem: format!("none of {} NavSatFix messages has a fix", fixes.len()),
        });
    }
    let after = valid.partition_point(|(t, _)| *t < stamp_s);
    if after > 0 && after < valid.len() {
        let (t0, f0) = valid[after - 1];
        let (t1, f1) = valid[after];
        if t1 - t0 <= 2.0 * max_gap_s {
            let a = if t1 > t0 {
                (stamp_s - t0) / (t1 - t0)
            } else {
                0.0
            };
            let mut f = f0.clone();
            f.latitude += a * (f1.latitude - f0.latitude);
            f.longitude += a * (f1.longitude - f0.longitude);
            f.altitude += a * (f1.altitude - f0.altitude);
            return Ok(f);
        }
    }
    let nearest = valid
        .iter()
        .min_by(|a, b| (a.0 - stamp_s).abs().total_cmp(&(b.0 - stamp_s).abs()))
        .expect("non-empty");
    if (nearest.0 - stamp_s).abs() > max_gap_s {
        return Err(UavError::MissingGps {
            what,
            problem: format!(
                "the nearest fix is {:.3} s away (limit {max_gap_s} s)",
                (nearest.0 - stamp_s).abs()
            ),
        });
    }
    Ok(nearest.1.clone())
}

/// Pixel → ground for one image: intrinsics, pose, and the height of the flat ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Georegistration {
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// The camera's pose in ENU.
    pub pose: CameraPose,
    /// ENU height (z) of the flat ground, metres.
    pub ground_z: f64,
}

impl Georegistration {
    /// The ENU ground point `(x, y)` seen at pixel `pixel_in_image` (continuous `(u, v)`).
    pub fn ground_from_pixel(&self, what: &str, pixel_in_image: [f64; 2]) -> Result<[f64; 2]> {
        let [u, v] = pixel_in_image;
        let k = &self.intrinsics;
        let ray_camera = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let ray_enu = self.pose.enu_from_camera * ray_camera;
        let height = self.pose.position_enu.z - self.ground_z;
        if height.is_nan() || height <= 0.0 {
            return Err(bad(
                what,
                format!("camera at {height:.2} m above the ground: it must be above it"),
            ));
        }
        // Rays close to the horizon (more than ~85° from nadir) are rejected too.
        if ray_enu.z.is_nan() || ray_enu.z >= -0.087 * ray_enu.norm() {
            return Err(UavError::NoGroundIntersection {
                what: what.to_string(),
                u,
                v,
            });
        }
        let s = -height / ray_enu.z;
        let p = self.pose.position_enu + ray_enu * s;
        Ok([p.x, p.y])
    }

    /// The pixel `(u, v)` at which the ground point `(x, y)` appears, if in front.
    pub fn pixel_from_ground(&self, ground_enu: [f64; 2]) -> Option<[f64; 2]> {
        let p = Vector3::new(ground_enu[0], ground_enu[1], self.ground_z);
        let c = self.pose.enu_from_camera.inverse() * (p - self.pose.position_enu);
        if c.z <= 0.0 {
            return None;
        }
        let k = &self.intrinsics;
        Some([k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy])
    }
}
