#pragma once
// Where a correspondence's point is seen from any camera of the ring (Schroers Sec. 4.2: the
// point's trajectory, back-projected, rotated and projected again, which Eq. 6 writes as linear
// interpolation on the cylinder phi_d through the point): the point triangulated from the two
// rays of a match, then placed in a panorama slice (geometry.md "Panorama slices") or in the
// view of the ring camera at any angle. Conventions: shared/spec/geometry.md, angles in the
// ring plane as azimuths. Templates on V = float or lanes::F4 (four vertices at once); pure
// functions, any thread.

#include <cmath>

#include "omnicap/pipeline/lanes.h"

namespace omnicap::pipeline {

/// A match's point triangulated from its two rays (Schroers Eq. 6: phi_d at the point's own
/// depth d, where the interpolation is exact, rather than d -> infinity). theta: its azimuth
/// from the pair's alpha_i; ru = r / D (D its horizontal distance from the centre, 0 at
/// infinity); h_i and h_j: the cylindrical height s at which camera i and j see it times their
/// distance from it over D, so that any ring camera at distance rho sees it at s = h / (rho / D)
/// (both the same for a consistent match; blended by t).
template <typename V>
struct RingPointOf {
  V theta, cos_theta, sin_theta;
  V ru;
  V h_i, h_j;
};

/// Where a camera's centre is off its ideal place on the ring, as a measured rig has it
/// (geometry.md: the ideal centre is r e(alpha)), in units of the ring radius r: `along` and
/// `across` in the ring plane, along e(alpha) (outward) and e(alpha + 90 degrees) (the way
/// azimuth grows), and `down` the height (world Y, down). The rectification turns each camera
/// to its ideal orientation, not to its ideal place: this is what is left.
struct RingOffset {
  double along = 0, across = 0, down = 0;
};

/// What triangulating one direction of a pair needs: the ring angle of the match's camera m
/// from the vertex's own camera o, and of o from camera i; and where o and m are off the ring
/// (in o's frame). The radius cancels out: the point comes out in units of it.
struct RingPair {
  float own_from_i = 0;  ///< alpha_o - alpha_i: 0 forward (o = i), dalpha backward
  float cos_own = 1, sin_own = 0;
  float cos_m = 1, sin_m = 0;  ///< of alpha_m - alpha_o: +dalpha forward, -dalpha backward
  bool forward = true;
  // The cameras' offsets (RingOffset) in o's frame, e(alpha_o) and e(alpha_o + 90 degrees).
  bool off_ring = false;  ///< any of the below is not 0
  float own_x = 0, own_y = 0, match_x = 0, match_y = 0;
  float match_norm2 = 1;                   ///< |C_m / r|^2
  float own_height = 0, match_height = 0;  ///< fy `down`: h over the ring adds it times r / D
};
/// `own` and `match`: cameras o (the vertex's) and m (its match's); `fy` is the focal length
/// of the heights s (the ideal camera's at the working scale).
[[nodiscard]] inline RingPair ring_pair(double dalpha, bool forward, const RingOffset& own = {},
                                        const RingOffset& match = {}, double fy = 0) {
  RingPair rp;
  rp.forward = forward;
  rp.own_from_i = forward ? 0.0F : static_cast<float>(dalpha);
  rp.cos_own = static_cast<float>(std::cos(forward ? 0.0 : dalpha));
  rp.sin_own = static_cast<float>(std::sin(forward ? 0.0 : dalpha));
  const double a = forward ? dalpha : -dalpha;  // alpha_m - alpha_o
  rp.cos_m = static_cast<float>(std::cos(a));
  rp.sin_m = static_cast<float>(std::sin(a));
  rp.off_ring = own.along != 0 || own.across != 0 || own.down != 0 || match.along != 0 ||
                match.across != 0 || match.down != 0;
  if (!rp.off_ring) return rp;
  // m's own frame is turned by a from o's.
  const double mx = match.along * std::cos(a) - match.across * std::sin(a);
  const double my = match.along * std::sin(a) + match.across * std::cos(a);
  rp.own_x = static_cast<float>(own.along);
  rp.own_y = static_cast<float>(own.across);
  rp.match_x = static_cast<float>(mx);
  rp.match_y = static_cast<float>(my);
  const double cx = std::cos(a) + mx, cy = std::sin(a) + my;
  rp.match_norm2 = static_cast<float>(cx * cx + cy * cy);
  rp.own_height = static_cast<float>(fy * own.down);
  rp.match_height = static_cast<float>(fy * match.down);
  return rp;
}

/// A point this near the ring (r / D above this: within a ninth of its radius, 2.2 cm on sim16)
/// is right in front of a lens, where no two cameras see anything sharp: such a match is wrong,
/// and the vertex is dropped rather than placed.
inline constexpr float kMaxRingOverDistance = 0.9F;

/// The point where the ray of the own camera o (angle omega_o from its axis, with its cos and
/// sin, and cylindrical height s_o) and the ray of its match in m (the same of it) cross. In
/// the ring plane with camera o at C_o = r e(alpha_o) looking along e(alpha_o), a ray of angle
/// omega has direction e(alpha_o + omega); the crossing is P = C_o + e_o / mu with
/// mu = sin(theta_m - theta_o) / ((C_m - C_o) x e_m): computed as mu, not as the distance, it
/// goes smoothly to 0 at infinity. Parallaxes beyond infinity (mu < 0: wrong matches) are taken
/// as infinity. Cameras off the ring (rp.off_ring) are crossed from where they are; h is then
/// the height over the ring plane. Returns where the point is not at the ring or inside it
/// (kMaxRingOverDistance; a bool, or a lane mask for F4).
template <typename V>
[[nodiscard]] inline auto ring_point(const RingPair& rp, V cos_o, V sin_o, V omega_o, V s_o,
                                     V cos_m, V sin_m, V s_m, RingPointOf<V>& out) {
  using namespace lanes;
  const V zero = s_o - s_o;
  // sin and cos of omega_m + (alpha_m - alpha_o): the match's ray from camera o's axis.
  const V sin_md = sin_m * rp.cos_m + cos_m * rp.sin_m;
  const V cos_md = cos_m * rp.cos_m - sin_m * rp.sin_m;
  const V cross = sin_md * cos_o - cos_md * sin_o;  // sin(theta_m - theta_o)
  V base = sin_m - sin_md;                          // (C_m - C_o) x e_m / r
  if (rp.off_ring) {
    base = base + ((rp.match_x - rp.own_x) * sin_md - (rp.match_y - rp.own_y) * cos_md);
  }
  V mu_r = cross / base;                 // r / (distance along o's ray)
  mu_r = pick(mu_r > zero, mu_r, zero);  // and NaN to 0
  // w = mu C_o + e_o in the frame of e_o: (e_o . w, e_o x w), with |w| = D mu; e_o . w > 0.
  V wx, wy;
  if (rp.off_ring) {  // C_o / r = (1 + own_x, own_y) in o's frame
    wx = 1 + mu_r * (cos_o * (1 + rp.own_x) + sin_o * rp.own_y);
    wy = mu_r * (cos_o * rp.own_y - sin_o * (1 + rp.own_x));
  } else {
    wx = 1 + mu_r * cos_o;
    wy = -mu_r * sin_o;
  }
  const V inv_w = inverse_root(wx * wx + wy * wy);
  const V ru = mu_r * inv_w;
  const V cos_delta = wx * inv_w, sin_delta = wy * inv_w;  // P's azimuth from o's ray
  // theta = alpha_o - alpha_i + omega_o + delta.
  const V cos_oi = cos_o * rp.cos_own - sin_o * rp.sin_own;
  const V sin_oi = sin_o * rp.cos_own + cos_o * rp.sin_own;
  out.theta = rp.own_from_i + omega_o + fast_atan(wy / wx);
  out.cos_theta = cos_oi * cos_delta - sin_oi * sin_delta;
  out.sin_theta = sin_oi * cos_delta + cos_oi * sin_delta;
  out.ru = ru;
  // Distances over D: from o, 1 / |w|; from m, |e_P - (r / D) e(alpha_m)| with the angle
  // theta_P - alpha_m = omega_o + delta - (alpha_m - alpha_o).
  const V cos_od = cos_o * rp.cos_m + sin_o * rp.sin_m;
  const V sin_od = sin_o * rp.cos_m - cos_o * rp.sin_m;
  const V cos_pm = cos_od * cos_delta - sin_od * sin_delta;
  // |e_P - ru e(alpha_m)| >= 1 - ru > 0.
  V rho2_m = 1 - 2 * ru * cos_pm + ru * ru;
  if (rp.off_ring) {
    // |e_P - ru C_m / r|, C_m / r = e(alpha_m) + the offset: e_P . offset from P's azimuth
    // from alpha_o, omega_o + delta.
    const V cos_p = cos_o * cos_delta - sin_o * sin_delta;
    const V sin_p = sin_o * cos_delta + cos_o * sin_delta;
    const V along_m = cos_pm + (cos_p * rp.match_x + sin_p * rp.match_y);
    rho2_m = 1 - 2 * ru * along_m + ru * ru * rp.match_norm2;
    rho2_m = higher(rho2_m, zero + 1e-12F);
  }
  const V rho_m = rho2_m * inverse_root(rho2_m);
  V h_o = s_o * inv_w;
  V h_m = s_m * rho_m;
  if (rp.off_ring) {  // heights over the camera, to heights over the ring plane
    h_o = h_o + rp.own_height * ru;
    h_m = h_m + rp.match_height * ru;
  }
  out.h_i = rp.forward ? h_o : h_m;
  out.h_j = rp.forward ? h_m : h_o;
  return ru < kMaxRingOverDistance;
}

/// Where the ring camera whose column at angle omega_u sees point p is, as the time t of the
/// pair (its ring angle alpha_i + t dalpha: the slice column follows from it), and the
/// cylindrical height s at which it sees p (the slice row is cy + s). sin_u, cos_u are
/// omega_u's; from the centre, p is asin((r / D) sin omega_u) beyond that camera ray's azimuth
/// (geometry.md).
template <typename V>
struct SliceTime {
  V t, s;
};
template <typename V>
[[nodiscard]] inline SliceTime<V> place_in_slice(const RingPointOf<V>& p, float omega_u,
                                                 float sin_u, float cos_u, float inv_dalpha) {
  using namespace lanes;
  const V sin_beta = p.ru * sin_u;
  const V cos2_beta = 1 - sin_beta * sin_beta;  // > 0: ru < 1
  const V inv_cos_beta = inverse_root(cos2_beta);
  SliceTime<V> out;
  out.t = (p.theta - omega_u + fast_atan(sin_beta * inv_cos_beta)) * inv_dalpha;
  const V cos_pu = cos_u * cos2_beta * inv_cos_beta + sin_u * sin_beta;
  // rho / D = |e_P - ru e(alpha)| >= 1 - ru > 0.
  const V inv_rho = inverse_root(1 - 2 * p.ru * cos_pu + p.ru * p.ru);
  out.s = ((1 - out.t) * p.h_i + out.t * p.h_j) * inv_rho;
  return out;
}

/// The angle omega from the optical axis and the cylindrical height s at which the ring camera
/// at alpha_i + t dalpha sees p (cos_t, sin_t: of t dalpha).
template <typename V>
struct ViewPoint {
  V omega, s;
};
template <typename V>
[[nodiscard]] inline ViewPoint<V> place_in_view(const RingPointOf<V>& p, float t, float dalpha,
                                                float cos_t, float sin_t) {
  using namespace lanes;
  // gamma = theta_P - alpha_t.
  const V cos_g = p.cos_theta * cos_t + p.sin_theta * sin_t;
  const V sin_g = p.sin_theta * cos_t - p.cos_theta * sin_t;
  ViewPoint<V> out;
  // 1 - ru cos(gamma) > 0: ru < kMaxRingOverDistance.
  out.omega = p.theta - t * dalpha + fast_atan(p.ru * sin_g / (1 - p.ru * cos_g));
  const V inv_rho = inverse_root(1 - 2 * p.ru * cos_g + p.ru * p.ru);
  out.s = ((1 - t) * p.h_i + t * p.h_j) * inv_rho;
  return out;
}

/// The other way round: the point on the ray of a slice column (ring angle alpha_i + t dalpha,
/// angle omega_u) that cameras i and j see with parallax omega_i - omega_j = `parallax`, and
/// where they see it. With the point at inverse distance nu along the ray,
/// P - C_i = (C_t - C_i) + e_u / nu, so seen from C_i it lies psi_i = atan2(nu A_perp,
/// 1 + nu A_par) from the ray's azimuth, A = C_t - C_i in the frame of e_u (B = C_t - C_j for
/// camera j); the parallax is dalpha + psi_i - psi_j. Its tangent rule makes that a quadratic in
/// nu, solved in closed form (the root that is 0 at infinity), and the tangent rule again gives
/// tan(omega_i) = tan(omega_u + t dalpha + psi_i) without an arc tangent: what the fill needs to
/// find the cameras' columns (cx + fx tan omega). The geometry of a column is computed once.
struct SliceRayGeometry {
  double a_par = 0, a_perp = 0, b_par = 0, b_perp = 0;  ///< A, B in units of the ring radius
  double tan_i = 0, tan_j = 0;  ///< tan of the ray's angle in camera i and j at infinity
  double dalpha = 0;
};
[[nodiscard]] inline SliceRayGeometry slice_ray_geometry(double dalpha, double omega_u, double t) {
  // Angles of C_i and C_j from the ray's azimuth theta_u = alpha_t + omega_u (C_t is at
  // -omega_u).
  const double phi_i = -(omega_u + t * dalpha);
  const double phi_j = (1 - t) * dalpha - omega_u;
  const double ct = std::cos(omega_u), st = -std::sin(omega_u);
  SliceRayGeometry g;
  g.a_par = ct - std::cos(phi_i);
  g.a_perp = st - std::sin(phi_i);
  g.b_par = ct - std::cos(phi_j);
  g.b_perp = st - std::sin(phi_j);
  g.tan_i = std::tan(-phi_i);
  g.tan_j = std::tan(-phi_j);
  g.dalpha = dalpha;
  return g;
}

/// Where cameras i and j see the point: tan of the angle from their axes, and the factor that
/// takes the slice's cylindrical height to theirs (s_i = scale_i s). `ok` is false where no
/// point in front of the cameras has that parallax (less than at infinity, or more than any).
struct SliceRayPoint {
  double tan_i = 0, tan_j = 0;
  double scale_i = 1, scale_j = 1;
  bool ok = false;
};
[[nodiscard]] inline SliceRayPoint point_on_slice_ray(const SliceRayGeometry& g, double parallax) {
  SliceRayPoint out;
  const double excess = parallax - g.dalpha;  // psi_i - psi_j
  if (!(excess >= 0 && excess < 1.5)) return out;
  // tan(psi_i - psi_j) = T with tan psi = nu perp / (1 + nu par), times both denominators:
  // q2 nu^2 + q1 nu + q0 = 0.
  const double big_t = std::tan(excess);
  const double q2 =
      (g.a_perp * g.b_par - g.b_perp * g.a_par) - big_t * (g.a_par * g.b_par + g.a_perp * g.b_perp);
  const double q1 = (g.a_perp - g.b_perp) - big_t * (g.a_par + g.b_par);
  const double q0 = -big_t;
  const double disc = q1 * q1 - 4 * q2 * q0;
  if (!(disc >= 0)) return out;
  // The root that goes to 0 with T, without cancellation: 2 q0 / (-q1 - sign(q1) sqrt(disc)).
  const double denominator = -q1 - std::copysign(std::sqrt(disc), q1);
  if (!(std::abs(denominator) > 1e-300)) return out;
  const double nu = 2 * q0 / denominator;  // in units of 1 / radius
  const double xa = 1 + nu * g.a_par, ya = nu * g.a_perp;
  const double xb = 1 + nu * g.b_par, yb = nu * g.b_perp;
  // In front of the slice's camera and of both others.
  if (!(nu >= 0 && xa > 0 && xb > 0)) return out;
  const double tan_psi_i = ya / xa, tan_psi_j = yb / xb;
  const double den_i = 1 - g.tan_i * tan_psi_i, den_j = 1 - g.tan_j * tan_psi_j;
  if (!(den_i > 0 && den_j > 0)) return out;  // past 90 degrees from the axis
  out.tan_i = (g.tan_i + tan_psi_i) / den_i;
  out.tan_j = (g.tan_j + tan_psi_j) / den_j;
  out.scale_i = 1 / std::sqrt(xa * xa + ya * ya);
  out.scale_j = 1 / std::sqrt(xb * xb + yb * yb);
  out.ok = true;
  return out;
}

}  // namespace omnicap::pipeline
