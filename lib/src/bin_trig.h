#pragma once
/// \file bin_trig.h
/// Private: sines and cosines of the MERL bin-centre angles (θh, θd, φd),
/// computed once, for the bases that evaluate a material at every bin centre
/// (the synthetic one in double, the neural one in float).

#include <merlfit/merl.h>

#include <cmath>

namespace merlfit {
namespace detail {

template <class T> struct BinTrig {
    T sth[kMerlThetaH], cth[kMerlThetaH];
    T std_[kMerlThetaD], ctd[kMerlThetaD];
    T spd[kMerlPhiD], cpd[kMerlPhiD];
};

template <class T> const BinTrig<T>& bin_trig()
{
    static const BinTrig<T> t = [] {
        BinTrig<T> r;
        double th, td, pd;
        for (int i = 0; i < kMerlThetaH; ++i) {
            merl_bin_center(merl_bin_index(i, 0, 0), th, td, pd);
            r.sth[i] = T(std::sin(th));
            r.cth[i] = T(std::cos(th));
        }
        for (int j = 0; j < kMerlThetaD; ++j) {
            merl_bin_center(merl_bin_index(0, j, 0), th, td, pd);
            r.std_[j] = T(std::sin(td));
            r.ctd[j] = T(std::cos(td));
        }
        for (int k = 0; k < kMerlPhiD; ++k) {
            merl_bin_center(merl_bin_index(0, 0, k), th, td, pd);
            r.spd[k] = T(std::sin(pd));
            r.cpd[k] = T(std::cos(pd));
        }
        return r;
    }();
    return t;
}

} // namespace detail
} // namespace merlfit
