#pragma once
/// \file geometry.h
/// World-frame conventions of SPEC §2: +Y up, camera on +Z looking toward -Z,
/// orthographic unit-sphere reflectance maps, lat-long and angular-map probes.

#include <cmath>

namespace merlfit {

/// A 3-vector in double precision (directions are unit length unless stated).
struct Vec3 {
    double x = 0, y = 0, z = 0;
};

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(double s, const Vec3& a) { return {s * a.x, s * a.y, s * a.z}; }
inline double dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(const Vec3& a, const Vec3& b)
{
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(const Vec3& a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalize(const Vec3& a)
{
    double l = length(a);
    return l > 0 ? (1.0 / l) * a : a;
}

constexpr double kPi = 3.14159265358979323846;

/// The fixed view direction of every reflectance-map pixel (toward the camera).
constexpr Vec3 kViewDirection = {0, 0, 1};

/// Sphere point of pixel (i, j) of a W×W reflectance map (j = 0 top row).
/// Returns false outside the disk x²+y² < 1; else sets the unit normal.
inline bool sphere_normal(int i, int j, int width, Vec3& normal)
{
    double x = 2.0 * (i + 0.5) / width - 1.0;
    double y = 1.0 - 2.0 * (j + 0.5) / width;
    double r2 = x * x + y * y;
    if (r2 >= 1.0)
        return false;
    normal = {x, y, std::sqrt(1.0 - r2)};
    return true;
}

/// Direction of lat-long texel centre (i, j) of a W×H probe, before rotation.
inline Vec3 latlong_direction(int i, int j, int width, int height)
{
    double u = (i + 0.5) / width, v = (j + 0.5) / height;
    double phi = 2.0 * kPi * (u - 0.5), theta = kPi * v;
    return {std::sin(theta) * std::sin(phi), std::cos(theta), -std::sin(theta) * std::cos(phi)};
}

/// Solid angle (sr) of lat-long texel row j of a W×H probe.
inline double latlong_solid_angle(int j, int width, int height)
{
    double theta = kPi * (j + 0.5) / height;
    return (2.0 * kPi / width) * (kPi / height) * std::sin(theta);
}

/// Direction of angular-map texel centre (i, j) of a W×W probe, before rotation.
/// Returns false outside the unit disk (those texels carry no light).
inline bool angular_direction(int i, int j, int width, Vec3& d, double* solid_angle = nullptr)
{
    double a = 2.0 * (i + 0.5) / width - 1.0;
    double b = 1.0 - 2.0 * (j + 0.5) / width;
    double r = std::sqrt(a * a + b * b);
    if (r > 1.0)
        return false;
    if (r < 1e-12) {
        d = {0, 0, -1};
        if (solid_angle)
            *solid_angle = kPi * kPi * (2.0 / width) * (2.0 / width);
        return true;
    }
    double s = std::sin(kPi * r);
    d = {a / r * s, b / r * s, -std::cos(kPi * r)};
    if (solid_angle)
        *solid_angle = kPi * s / r * (2.0 / width) * (2.0 / width);
    return true;
}

/// Turns a direction about +Y by `degrees`, counter-clockwise seen from above
/// (+X toward -Z for +90), as the probe option rotate=DEG.
inline Vec3 rotate_about_y(const Vec3& d, double degrees)
{
    double a = degrees * kPi / 180.0, c = std::cos(a), s = std::sin(a);
    return {c * d.x + s * d.z, d.y, -s * d.x + c * d.z};
}

} // namespace merlfit
