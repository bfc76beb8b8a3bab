#pragma once
/// \file scene.h
/// The Python-side values of a probe and a map (shared by scene.cpp and fit.cpp).

#include "bindings.h"

#include <string>
#include <vector>

namespace merlfit_python {

/// A probe and the text that names it with its options (merlfit:probe).
struct PyProbe {
    merlfit::Probe probe;
    std::string key;
};

/// A reflectance map and the name used in messages.
struct PyMap {
    merlfit::ReflectanceMap map;
    std::string name;
};

/// H x W x 4 array of `rgb` (3 per used pixel of `geometry`), alpha 1 on them.
FloatArray map_array(const merlfit::ReflectanceMap& geometry, const std::vector<float>& rgb);

} // namespace merlfit_python
