// obr-pin's native shim: Pinocchio's algorithms on a model rebuilt from plain arrays, behind a C ABI.
//
// Why it exists: the closed-loop kernels of obr_pin.closed_loop call Pinocchio once or twice a
// state; through the Python binding each call returns to the interpreter, which costs more than the
// algorithm itself on this 15-joint model. Compiled (numba) loops call these functions directly.
//
// Nothing of the `pin` wheel's C++ objects crosses this boundary: Python hands over arrays (joint
// types, parents, placements, inertias, armature, gravity, the loop constraints), the shim builds
// its own pinocchio::Model from them with Pinocchio's header-only templates, and it hands back the
// addresses of its Data's arrays. So there is no ABI coupling to the wheel's libraries; every symbol
// but the extern "C" ones below is hidden (-fvisibility=hidden).
//
// The joint collection holds only the 1-DOF joints a URDF of revolute and prismatic joints gives
// (and the mimic joint, which Pinocchio's Model requires of any collection):
// Pinocchio's algorithms visit joints through a boost::variant of the collection, and eight
// alternatives instead of the default twenty-five cut the compile time and the dispatch per joint.
//
// Layouts (all doubles, SI): a placement is 12 values, the rotation column-major then the
// translation; an inertia is 10 values, mass, lever (3, in the joint frame), then the rotational
// inertia about the centre of mass xx, xy, yy, xz, yz, zz (Pinocchio's Symmetric3 order).

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/constraints.hpp>

#include <cstring>
#include <limits>
#include <new>
#include <vector>

namespace obr
{
  template<typename _Scalar, int _Options>
  struct JointCollectionOneDofTpl
  {
    typedef _Scalar Scalar;
    static constexpr int Options = _Options;
    typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
    typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
    typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
    typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
    typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
    typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
    typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
    typedef pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options> JointModelPrismaticUnaligned;
    typedef boost::variant<
      JointModelRX, JointModelRY, JointModelRZ, JointModelRevoluteUnaligned, JointModelPX, JointModelPY,
      JointModelPZ, JointModelPrismaticUnaligned,
      boost::recursive_wrapper<pinocchio::JointModelMimicTpl<Scalar, Options, JointCollectionOneDofTpl>>>
      JointModelVariant;

    typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
    typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
    typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
    typedef pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options> JointDataRevoluteUnaligned;
    typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 0> JointDataPX;
    typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 1> JointDataPY;
    typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 2> JointDataPZ;
    typedef pinocchio::JointDataPrismaticUnalignedTpl<Scalar, Options> JointDataPrismaticUnaligned;
    typedef boost::variant<
      JointDataRX, JointDataRY, JointDataRZ, JointDataRevoluteUnaligned, JointDataPX, JointDataPY,
      JointDataPZ, JointDataPrismaticUnaligned,
      boost::recursive_wrapper<pinocchio::JointDataMimicTpl<Scalar, Options, JointCollectionOneDofTpl>>>
      JointDataVariant;
  };

  typedef pinocchio::ModelTpl<double, 0, JointCollectionOneDofTpl> Model;
  typedef pinocchio::DataTpl<double, 0, JointCollectionOneDofTpl> Data;
  typedef pinocchio::RigidConstraintModelTpl<double, 0> Constraint;
  typedef pinocchio::RigidConstraintDataTpl<double, 0> ConstraintData;
  typedef Eigen::Map<const Eigen::VectorXd> In;

  struct Shim
  {
    Model model;
    Data * data = nullptr;
    std::vector<Constraint, Eigen::aligned_allocator<Constraint>> constraints;
    std::vector<ConstraintData, Eigen::aligned_allocator<ConstraintData>> constraint_data;
    pinocchio::ProximalSettingsTpl<double> settings;
    Eigen::MatrixXd constraint_jacobian;
    Eigen::VectorXd zero;  // nv zeros: the acceleration of the velocity terms
    // the source model's parameters in its own memory (obr_shim_bind): inertias (njoints x 10),
    // joint placements (njoints x 12), armature (nv), gravity (6), and what was last copied in
    const double * source[4] = {nullptr, nullptr, nullptr, nullptr};
    std::size_t sizes[4] = {0, 0, 0, 0};
    std::vector<double> snapshot;
    ~Shim() { delete data; }
  };

  pinocchio::SE3 placement(const double * p)
  {
    Eigen::Map<const Eigen::Matrix3d> R(p);
    Eigen::Map<const Eigen::Vector3d> t(p + 9);
    return pinocchio::SE3(R, t);
  }

  pinocchio::Inertia inertia(const double * in)
  {
    const pinocchio::Symmetric3 rotational(in[4], in[5], in[6], in[7], in[8], in[9]);
    return pinocchio::Inertia(in[0], Eigen::Vector3d(in[1], in[2], in[3]), rotational);
  }

  // Copy the source model's parameters in if they changed since the last call (a compare of a few
  // hundred doubles when they did not): the shim computes with the model as it is now.
  void sync(Shim & s)
  {
    if (!s.source[0])
      return;
    std::size_t offset = 0;
    bool same = true;
    for (int k = 0; k < 4 && same; ++k)
    {
      same = std::memcmp(s.source[k], s.snapshot.data() + offset, s.sizes[k] * sizeof(double)) == 0;
      offset += s.sizes[k];
    }
    if (same)
      return;
    offset = 0;
    for (int k = 0; k < 4; ++k)
    {
      std::memcpy(s.snapshot.data() + offset, s.source[k], s.sizes[k] * sizeof(double));
      offset += s.sizes[k];
    }
    Model & m = s.model;
    for (int i = 1; i < m.njoints; ++i)
    {
      m.inertias[(std::size_t)i] = inertia(s.source[0] + 10 * i);
      m.jointPlacements[(std::size_t)i] = placement(s.source[1] + 12 * i);
    }
    m.armature = Eigen::Map<const Eigen::VectorXd>(s.source[2], m.nv);
    m.gravity = pinocchio::Motion(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(s.source[3]));
  }
} // namespace obr

#define OBR_EXPORT extern "C" __attribute__((visibility("default")))

namespace obr
{
  // No C++ exception may cross the C ABI (it would terminate the interpreter): an algorithm that
  // throws leaves NaN in every result array instead, which the kernels' finiteness checks turn
  // into the Python path's typed errors.
  void poison(Shim & s)
  {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    Data & d = *s.data;
    for (std::size_t i = 0; i < d.oMi.size(); ++i)
    {
      d.oMi[i].rotation().setConstant(nan);
      d.oMi[i].translation().setConstant(nan);
      d.v[i].toVector().setConstant(nan);
      d.a[i].toVector().setConstant(nan);
    }
    d.J.setConstant(nan);
    d.M.setConstant(nan);
    d.nle.setConstant(nan);
    d.g.setConstant(nan);
    d.tau.setConstant(nan);
    d.ddq.setConstant(nan);
    s.constraint_jacobian.setConstant(nan);
  }
} // namespace obr

#define OBR_GUARDED(...)                                                                                  \
  try                                                                                                     \
  {                                                                                                       \
    __VA_ARGS__;                                                                                          \
  }                                                                                                       \
  catch (...)                                                                                             \
  {                                                                                                       \
    obr::poison(s);                                                                                       \
  }

// The shim's ABI version: Python refuses a library whose version differs from the one it expects.
OBR_EXPORT int obr_shim_abi() { return 6; }

// A model of njoints joints (joint 0 the universe, its entries ignored). types[i]: 0-2 revolute
// about x, y, z; 3 revolute about axes[3i:3i+3]; 4-6 prismatic along x, y, z; 7 prismatic along
// axes[3i:3i+3]. Returns a handle, or null (unknown joint type, a parent not before its child, or
// an allocation failure).
OBR_EXPORT void * obr_shim_new(
  int njoints, const int * parents, const int * types, const double * axes, const double * placements,
  const double * inertias, const double * armature, const double * gravity)
{
  using namespace pinocchio;
  typedef obr::JointCollectionOneDofTpl<double, 0> C;
  obr::Shim * s = new (std::nothrow) obr::Shim();
  if (!s)
    return nullptr;
  try
  {
    obr::Model & m = s->model;
    for (int i = 1; i < njoints; ++i)
    {
      if (parents[i] < 0 || parents[i] >= i)
        throw std::invalid_argument("parent");
      const SE3 at = obr::placement(placements + 12 * i);
      const Eigen::Vector3d axis(axes[3 * i], axes[3 * i + 1], axes[3 * i + 2]);
      const std::string name = "joint" + std::to_string(i);
      const JointIndex parent = (JointIndex)parents[i];
      JointIndex id;
      switch (types[i])
      {
      case 0: id = m.addJoint(parent, C::JointModelRX(), at, name); break;
      case 1: id = m.addJoint(parent, C::JointModelRY(), at, name); break;
      case 2: id = m.addJoint(parent, C::JointModelRZ(), at, name); break;
      case 3: id = m.addJoint(parent, C::JointModelRevoluteUnaligned(axis), at, name); break;
      case 4: id = m.addJoint(parent, C::JointModelPX(), at, name); break;
      case 5: id = m.addJoint(parent, C::JointModelPY(), at, name); break;
      case 6: id = m.addJoint(parent, C::JointModelPZ(), at, name); break;
      case 7: id = m.addJoint(parent, C::JointModelPrismaticUnaligned(axis), at, name); break;
      default: throw std::invalid_argument("joint type");
      }
      m.appendBodyToJoint(id, obr::inertia(inertias + 10 * i), SE3::Identity());
    }
    m.armature = Eigen::Map<const Eigen::VectorXd>(armature, m.nv);
    m.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
    s->data = new obr::Data(m);
    s->zero = Eigen::VectorXd::Zero(m.nv);
  }
  catch (...)
  {
    delete s;
    return nullptr;
  }
  return s;
}

OBR_EXPORT void obr_shim_free(void * handle) { delete (obr::Shim *)handle; }

// Bind the source model's parameters in its own memory (the layouts above; gravity linear then
// angular): every algorithm call first copies them in if they changed. The memory must outlive the
// shim (Python keeps the pin.Model alive).
OBR_EXPORT void obr_shim_bind(
  void * handle, const double * inertias, const double * placements, const double * armature, const double * gravity)
{
  obr::Shim & s = *(obr::Shim *)handle;
  const std::size_t n = (std::size_t)s.model.njoints;
  const double * sources[4] = {inertias, placements, armature, gravity};
  const std::size_t sizes[4] = {10 * n, 12 * n, (std::size_t)s.model.nv, 6};
  std::size_t total = 0;
  for (int k = 0; k < 4; ++k)
  {
    s.source[k] = sources[k];
    s.sizes[k] = sizes[k];
    total += sizes[k];
  }
  try
  {
    s.snapshot.assign(total, std::numeric_limits<double>::quiet_NaN());  // NaN: the first call copies
    obr::sync(s);
  }
  catch (...)  // no memory for the snapshot: follow nothing (the model as built)
  {
    for (int k = 0; k < 4; ++k)
      s.source[k] = nullptr;
  }
}

// Adds a loop constraint, expressed in its LOCAL frame: dimension 3 (a point) or 6 (a weld)
// between joint1 and joint2 at the given placements, with Baumgarte gains kp [1/s^2], kd [1/s].
// Returns its index, or -1 (bad dimension or joint index).
OBR_EXPORT int obr_shim_add_constraint(
  void * handle, int dimension, int joint1, int joint2, const double * placement1, const double * placement2,
  double kp, double kd)
{
  obr::Shim & s = *(obr::Shim *)handle;
  if ((dimension != 3 && dimension != 6) || joint1 < 0 || joint2 < 0 || joint1 >= s.model.njoints
      || joint2 >= s.model.njoints)
    return -1;
  try
  {
    const pinocchio::ContactType type = dimension == 3 ? pinocchio::CONTACT_3D : pinocchio::CONTACT_6D;
    obr::Constraint c(
      type, s.model, (pinocchio::JointIndex)joint1, obr::placement(placement1), (pinocchio::JointIndex)joint2,
      obr::placement(placement2), pinocchio::LOCAL);
    c.setBaumgarteCorrectorParameters(pinocchio::BaumgarteCorrectorParametersTpl<double>(kp, kd));
    s.constraints.push_back(c);
    s.constraint_data.push_back(obr::ConstraintData(c));
  }
  catch (...)
  {
    return -1;
  }
  return (int)s.constraints.size() - 1;
}

// Prepares the constraint dynamics once the constraints are added (proximal settings: absolute
// accuracy, mu, iterations). Returns 0, or -1 where Pinocchio refused them.
OBR_EXPORT int obr_shim_init_constraints(void * handle, double accuracy, double mu, int iterations)
{
  obr::Shim & s = *(obr::Shim *)handle;
  try
  {
    s.settings = pinocchio::ProximalSettingsTpl<double>(accuracy, mu, iterations);
    pinocchio::initConstraintDynamics(s.model, *s.data, s.constraints, s.constraint_data);
    int rows = 0;
    for (const obr::Constraint & c : s.constraints)
      rows += c.residualSize();
    s.constraint_jacobian.setZero(rows, s.model.nv);
  }
  catch (...)
  {
    return -1;
  }
  return 0;
}

OBR_EXPORT void obr_shim_forward_kinematics(void * handle, const double * q)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::forwardKinematics(s.model, *s.data, obr::In(q, s.model.nq));
  })
}

OBR_EXPORT void obr_shim_joint_jacobians(void * handle, const double * q)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::computeJointJacobians(s.model, *s.data, obr::In(q, s.model.nq));
  })
}

OBR_EXPORT void obr_shim_all_terms(void * handle, const double * q, const double * v)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::computeAllTerms(s.model, *s.data, obr::In(q, s.model.nq), obr::In(v, s.model.nv));
  // the algorithm fills the upper triangle; the binding returns M symmetric, and so does this
  s.data->M.triangularView<Eigen::StrictlyLower>() = s.data->M.transpose().triangularView<Eigen::StrictlyLower>();
  })
}

// The CRBA (world convention): placements, the world joint Jacobian J and M (made symmetric).
OBR_EXPORT void obr_shim_crba(void * handle, const double * q)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::crba(s.model, *s.data, obr::In(q, s.model.nq), pinocchio::Convention::WORLD);
  s.data->M.triangularView<Eigen::StrictlyLower>() = s.data->M.transpose().triangularView<Eigen::StrictlyLower>();
  })
}

// The generalized gravity g(q) into the g array.
OBR_EXPORT void obr_shim_gravity(void * handle, const double * q)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::computeGeneralizedGravity(s.model, *s.data, obr::In(q, s.model.nq));
  })
}

// The velocity terms at q (placements there already, e.g. by obr_shim_crba): RNEA at zero joint
// acceleration, so tau = nle = C v + g, and the joint velocities (v array) and the joint
// accelerations at zero joint acceleration without gravity (a array: RNEA itself leaves them with
// gravity in a_gf, a_gf[i] = a[i] + iXo (-g), so a[i] = a_gf[i] + oMi[i]^-1 g), as computeAllTerms's.
OBR_EXPORT void obr_shim_velocity_terms(void * handle, const double * q, const double * v)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  obr::Data & d = *s.data;
  pinocchio::rnea(s.model, d, obr::In(q, s.model.nq), obr::In(v, s.model.nv), s.zero);
  for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)s.model.njoints; ++i)
    d.a[i] = d.a_gf[i] + d.oMi[i].actInv(s.model.gravity);
  })
}

// The velocity terms and the gravity right after obr_shim_crba at q, from what the CRBA left (the
// placements oMi, the world joint Jacobian J, whose columns are the joints' motion subspaces in the
// world, and the centroidal map Ag = oYcrb_i S_i, the subtree's composite inertia times them): the
// same quantities as obr_shim_velocity_terms and obr_shim_gravity, without their two traversals that
// compute the kinematics again. Newton-Euler in the world frame (every motion and force at the
// world origin, so the backward pass needs no transforms): ov_i = ov_p + S_i v_i, oa_i = oa_p +
// ov_i x S_i v_i (zero joint acceleration), of_i = oI_i (oa_i - g) + ov_i x* oI_i ov_i with
// oI_i = oMi.act(I_i), then tau_k = S_k . (sum of of over the subtree) (nle = C v + g, into the tau
// array); with_gravity: g_k = -Ag_k . g (the subtree's weight on S_k, into the g array). The joint
// velocities and the accelerations without gravity go into the v and a arrays in each joint's frame
// (oMi^-1 ov, oMi^-1 oa), as computeAllTerms's. 1-DOF joints only (the collection's; a model with
// a mimic joint takes the two-traversal path: this returns -1 and does nothing), armature enters
// only through M (zero joint acceleration).
OBR_EXPORT int obr_shim_crba_terms(void * handle, const double * v, int with_gravity)
{
  obr::Shim & s = *(obr::Shim *)handle;
  const obr::Model & m = s.model;
  for (int i = 1; i < m.njoints; ++i)
    if (m.nvs[(std::size_t)i] != 1 || m.idx_vs[(std::size_t)i] >= m.nv)
      return -1;
  OBR_GUARDED({
  obr::Data & d = *s.data;
  const pinocchio::Motion minus_g = -m.gravity;
  for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)m.njoints; ++i)
  {
    const pinocchio::JointIndex parent = m.parents[i];
    const int k = m.idx_vs[i];
    const pinocchio::Motion joint(d.J.col(k) * v[k]);
    if (parent > 0)
    {
      d.ov[i] = d.ov[parent] + joint;
      d.oa[i] = d.oa[parent] + d.ov[i].cross(joint);
    }
    else
    {
      d.ov[i] = joint;
      d.oa[i].setZero();  // joint x joint
    }
    const pinocchio::Inertia body = d.oMi[i].act(m.inertias[i]);
    d.oh[i] = body * d.ov[i];
    d.of[i] = body * (d.oa[i] + minus_g) + d.ov[i].cross(d.oh[i]);
    d.v[i] = d.oMi[i].actInv(d.ov[i]);
    d.a[i] = d.oMi[i].actInv(d.oa[i]);
  }
  for (pinocchio::JointIndex i = (pinocchio::JointIndex)m.njoints - 1; i >= 1; --i)
  {
    const int k = m.idx_vs[i];
    d.tau[k] = d.J.col(k).dot(d.of[i].toVector());
    const pinocchio::JointIndex parent = m.parents[i];
    if (parent > 0)
      d.of[parent] += d.of[i];
  }
  if (with_gravity)
    for (int k = 0; k < m.nv; ++k)
      d.g[k] = -d.Ag.col(k).dot(m.gravity.toVector());
  })
  return 0;
}

// RNEA: tau = M a + C v + g into the tau array (the joint velocities into the v array).
OBR_EXPORT void obr_shim_rnea(void * handle, const double * q, const double * v, const double * a)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::rnea(s.model, *s.data, obr::In(q, s.model.nq), obr::In(v, s.model.nv), obr::In(a, s.model.nv));
  })
}

// pinocchio::constraintDynamics with the constraints and settings above; the accelerations land in
// the array obr_shim_array(handle, 7) points to.
OBR_EXPORT void obr_shim_constraint_dynamics(void * handle, const double * q, const double * v, const double * tau)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  obr::sync(s);
  pinocchio::constraintDynamics(
    s.model, *s.data, obr::In(q, s.model.nq), obr::In(v, s.model.nv), obr::In(tau, s.model.nv), s.constraints,
    s.constraint_data, s.settings);
  })
}

// The constraints' Jacobian (rows x nv, column-major) at the data's present state, into the array
// obr_shim_array(handle, 8) points to.
OBR_EXPORT void obr_shim_constraints_jacobian(void * handle)
{
  obr::Shim & s = *(obr::Shim *)handle;
  OBR_GUARDED({
  s.constraint_jacobian.setZero();
  pinocchio::getConstraintsJacobian(s.model, *s.data, s.constraints, s.constraint_data, s.constraint_jacobian);
  })
}

// Addresses of the data's arrays: 0 oMi (njoints x 12), 1 v (njoints x 6, linear then angular),
// 2 a (njoints x 6), 3 J (6 x nv, column-major), 4 M (nv x nv), 5 nle, 6 g, 7 ddq, 8 the
// constraints' Jacobian (rows x nv, column-major), 9 tau (rnea's result).
OBR_EXPORT const double * obr_shim_array(void * handle, int which)
{
  obr::Shim & s = *(obr::Shim *)handle;
  obr::Data & d = *s.data;
  switch (which)
  {
  case 0: return d.oMi[0].rotation().data();
  case 1: return d.v[0].linear().data();
  case 2: return d.a[0].linear().data();
  case 3: return d.J.data();
  case 4: return d.M.data();
  case 5: return d.nle.data();
  case 6: return d.g.data();
  case 7: return d.ddq.data();
  case 8: return s.constraint_jacobian.data();
  case 9: return d.tau.data();
  default: return nullptr;
  }
}

// Addresses in constraint i's data: 0 oMc1 (12: rotation column-major, translation), 1 oMc2 (12),
// 2 contact_placement_error (6, linear then angular).
OBR_EXPORT const double * obr_shim_constraint_array(void * handle, int i, int which)
{
  obr::Shim & s = *(obr::Shim *)handle;
  if (i < 0 || i >= (int)s.constraint_data.size())
    return nullptr;
  obr::ConstraintData & c = s.constraint_data[(size_t)i];
  switch (which)
  {
  case 0: return c.oMc1.rotation().data();
  case 1: return c.oMc2.rotation().data();
  case 2: return c.contact_placement_error.linear().data();
  default: return nullptr;
  }
}
