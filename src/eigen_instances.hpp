// The Eigen decompositions of dynamic-size double matrices that the kernels use, declared
// as explicit instantiations (extern template): every translation unit that uses them
// calls the one copy compiled in eigen_instances.cpp instead of instantiating and
// optimising its own (JacobiSVD with its QR preconditioners, the LUs and LLT's
// factorisation cost about 17 s of compile CPU in each file; docs/benchmarks.md, "Build").
// The same template code at the same flags: the same results, to the bit.
//
// Included in every C++ file of the kernels through precompiled.hpp (CMakeLists.txt,
// target_precompile_headers); a build without precompiled headers is only slower.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SVD>

extern template class Eigen::JacobiSVD<Eigen::MatrixXd>;
extern template class Eigen::PartialPivLU<Eigen::MatrixXd>;
extern template class Eigen::FullPivLU<Eigen::MatrixXd>;
extern template class Eigen::LLT<Eigen::MatrixXd>;
// LLT::compute is a member template: its instance for a MatrixXd argument
extern template Eigen::LLT<Eigen::MatrixXd>& Eigen::LLT<Eigen::MatrixXd>::compute<Eigen::MatrixXd>(
    const Eigen::EigenBase<Eigen::MatrixXd>&);
