//! Robot parameters (paper Table 4) and the constant planar tree built from them.
//!
//! The robot is a planar tree of ten rigid bodies on a floating base
//! (MODEL.md sections 2-3):
//!
//! | body | name | parent | proximal joint | dof |
//! |---|---|---|---|---|
//! | 0 | `bB` rear trunk | world | H_B = (x_hB, y_hB) | 0, 1, 2 (x_hB, y_hB, phi_B) |
//! | 1 | `bF` front trunk | bB | S = H_B + l_bB e(psi_bB) | 3 (phi_S) |
//! | 2, 3 | FL thigh, shank | bF, 2 | H_F = S + l_bF e(psi_bF), K_FL | 4, 5 |
//! | 4, 5 | FR thigh, shank | bF, 4 | H_F, K_FR | 6, 7 |
//! | 6, 7 | BL thigh, shank | bB, 6 | H_B, K_BL | 8, 9 |
//! | 8, 9 | BR thigh, shank | bB, 8 | H_B, K_BR | 10, 11 |
//!
//! Every body's frame has its origin at its proximal joint and its x axis along the
//! body; its absolute angle is its parent's plus its joint coordinate. A child's joint
//! sits on the parent's axis at distance `joint_offset` from the parent's origin.
//! Body `b >= 1` is moved by coordinate `b + 2`.

use crate::error::{Error, Result};

/// Number of generalised coordinates.
pub const NQ: usize = 12;
/// Number of rigid bodies.
pub const NB: usize = 10;
/// Number of joint torques (coordinates 4..11).
pub const NU: usize = 8;
/// Number of toes.
pub const NTOE: usize = 4;

/// Names of the generalised coordinates, MODEL.md section 2.
pub const COORDINATE_NAMES: [&str; NQ] = [
    "x_hB", "y_hB", "phi_B", "phi_S", "a_hFL", "a_kFL", "a_hFR", "a_kFR", "a_hBL", "a_kBL",
    "a_hBR", "a_kBR",
];
/// Names of the bodies.
pub const BODY_NAMES: [&str; NB] = [
    "bB", "bF", "thigh_FL", "shank_FL", "thigh_FR", "shank_FR", "thigh_BL", "shank_BL", "thigh_BR",
    "shank_BR",
];
/// Names of the toes, in the order of every toe array.
pub const TOE_NAMES: [&str; NTOE] = ["FL", "FR", "BL", "BR"];

/// The shank each toe is on ([`Model::toe_body`]).
pub const TOE_BODY: [usize; NTOE] = [3, 5, 7, 9];

/// Marker for the root body's parent.
pub const ROOT: usize = usize::MAX;

/// Parent of each body (the tree of the table above), as a constant so that the sweeps
/// over the tree compile with every index known.
pub const PARENT: [usize; NB] = [ROOT, 0, 1, 2, 1, 4, 0, 6, 0, 8];

/// Names of the rotor inertias (armatures) of the nine joints in errors: `armature_`
/// and the joint's coordinate name, coordinates 3..11.
pub const ARMATURE_NAMES: [&str; NQ - 3] = [
    "armature_phi_S",
    "armature_a_hFL",
    "armature_a_kFL",
    "armature_a_hFR",
    "armature_a_kFR",
    "armature_a_hBL",
    "armature_a_kBL",
    "armature_a_hBR",
    "armature_a_kBR",
];

/// Largest rotor inertia (armature) accepted \[kg m^2\], the bound of the body inertias.
pub const ARMATURE_MAX: f64 = 1e12;

/// Valid range `[lo, hi]` of each robot parameter, and the range in words.
pub const PARAMETER_RANGES: [(&[&str], f64, f64, &str); 7] = [
    (
        &["m_bB", "m_bF", "m1", "m2"],
        f64::MIN_POSITIVE,
        1e6,
        "a mass in (0, 1e6] kg",
    ),
    (
        &["l_bB", "l_bF", "l1", "l2"],
        f64::MIN_POSITIVE,
        1e3,
        "a length in (0, 1e3] m",
    ),
    (
        &["J_bB", "J_bF", "J1", "J2"],
        f64::MIN_POSITIVE,
        1e12,
        "an inertia in (0, 1e12] kg m^2",
    ),
    (
        &["c_bB", "c_bF", "c1", "c2"],
        -1e3,
        1e3,
        "a CoM offset in [-1e3, 1e3] m",
    ),
    (&["g"], -1e3, 1e3, "a gravity in [-1e3, 1e3] m/s^2"),
    (&["k_s"], 0.0, 1e12, "a stiffness in [0, 1e12] N m/rad"),
    (&["c_s"], 0.0, 1e12, "a damping in [0, 1e12] N m s/rad"),
];

/// Physical parameters of the robot. Names follow the paper (Table 4, eq. 17, Appendix A).
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotParams {
    /// Rear trunk mass \[kg\].
    pub m_bB: f64,
    /// Front trunk mass \[kg\].
    pub m_bF: f64,
    /// Thigh mass \[kg\] (each of four).
    pub m1: f64,
    /// Shank mass \[kg\] (each of four).
    pub m2: f64,
    /// Rear trunk length H_B -> S \[m\].
    pub l_bB: f64,
    /// Front trunk length S -> H_F \[m\].
    pub l_bF: f64,
    /// Thigh length \[m\].
    pub l1: f64,
    /// Shank length \[m\].
    pub l2: f64,
    /// Gravity \[m/s^2\], acting along -y.
    pub g: f64,
    /// Spine torsion-spring stiffness k_s \[N m/rad\] (potential k_s phi_S^2 / 2).
    pub k_s: f64,
    /// Spine damper c_s \[N m s/rad\]: the generalised force `c_s qd_3` in row 3 beside
    /// the spring's `k_s phi_S` (dissipated power `c_s qd_3^2`; docs/damper.md). Not
    /// among the 18 parameters of the parameter derivatives.
    pub c_s: f64,
    /// CoM distance of the rear trunk from H_B along its axis \[m\] (default l_bB / 2).
    pub c_bB: f64,
    /// CoM distance of the front trunk from S \[m\] (default l_bF / 2).
    pub c_bF: f64,
    /// CoM distance of a thigh from its hip \[m\] (default l1 / 2).
    pub c1: f64,
    /// CoM distance of a shank from its knee \[m\] (default l2 / 2).
    pub c2: f64,
    /// Rear trunk inertia about its CoM \[kg m^2\] (default m l^2 / 12).
    pub J_bB: f64,
    /// Front trunk inertia about its CoM \[kg m^2\].
    pub J_bF: f64,
    /// Thigh inertia about its CoM \[kg m^2\].
    pub J1: f64,
    /// Shank inertia about its CoM \[kg m^2\].
    pub J2: f64,
}

impl RobotParams {
    /// Uniform slender rods: CoM at the midpoint, inertia m l^2 / 12 (MODEL.md section 3).
    #[allow(non_snake_case, clippy::too_many_arguments)]
    pub fn uniform_rods(
        m_bB: f64,
        m_bF: f64,
        m1: f64,
        m2: f64,
        l_bB: f64,
        l_bF: f64,
        l1: f64,
        l2: f64,
        g: f64,
        k_s: f64,
    ) -> Self {
        RobotParams {
            m_bB,
            m_bF,
            m1,
            m2,
            l_bB,
            l_bF,
            l1,
            l2,
            g,
            k_s,
            c_s: 0.0,
            c_bB: l_bB / 2.0,
            c_bF: l_bF / 2.0,
            c1: l1 / 2.0,
            c2: l2 / 2.0,
            J_bB: m_bB * l_bB * l_bB / 12.0,
            J_bF: m_bF * l_bF * l_bF / 12.0,
            J1: m1 * l1 * l1 / 12.0,
            J2: m2 * l2 * l2 / 12.0,
        }
    }

    /// BQR3 of the paper's Table 4, g = 9.81, k_s = 0, c_s = 0.
    pub fn bqr3() -> Self {
        Self::uniform_rods(10.72, 16.08, 2.6, 0.81, 0.24, 0.36, 0.42, 0.42, 9.81, 0.0)
    }

    /// Check every parameter against its valid range ([`PARAMETER_RANGES`]); the error
    /// names the first bad one. The ranges keep every product the dynamics forms (M,
    /// C, G, energies) far inside float64 for states of the sane range.
    pub fn validate(&self) -> Result<()> {
        let values = [
            ("m_bB", self.m_bB),
            ("m_bF", self.m_bF),
            ("m1", self.m1),
            ("m2", self.m2),
            ("l_bB", self.l_bB),
            ("l_bF", self.l_bF),
            ("l1", self.l1),
            ("l2", self.l2),
            ("J_bB", self.J_bB),
            ("J_bF", self.J_bF),
            ("J1", self.J1),
            ("J2", self.J2),
            ("c_bB", self.c_bB),
            ("c_bF", self.c_bF),
            ("c1", self.c1),
            ("c2", self.c2),
            ("g", self.g),
            ("k_s", self.k_s),
            ("c_s", self.c_s),
        ];
        for (name, value) in values {
            let range = PARAMETER_RANGES
                .iter()
                .find(|r| r.0.contains(&name))
                .expect("every parameter has a range");
            if !(value.is_finite() && value >= range.1 && value <= range.2) {
                return Err(Error::InvalidParameter {
                    name,
                    value,
                    expected: range.3,
                });
            }
        }
        Ok(())
    }

    /// Trunk mass m0 = m_bB + m_bF (eq. 1).
    pub fn m0(&self) -> f64 {
        self.m_bB + self.m_bF
    }

    /// Whole-robot mass (trunk plus four thighs and four shanks).
    pub fn total_mass(&self) -> f64 {
        self.m0() + 4.0 * (self.m1 + self.m2)
    }
}

impl Default for RobotParams {
    fn default() -> Self {
        Self::bqr3()
    }
}

/// The constant planar tree: per-body mass, inertia, CoM offset and joint placement.
/// Built once from validated [`RobotParams`]; every algorithm takes `&Model`.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The parameters the tree was built from.
    pub params: RobotParams,
    /// Distance of the body's proximal joint from its parent's origin, along the parent's axis.
    pub joint_offset: [f64; NB],
    /// CoM distance from the body's origin along its axis.
    pub com_offset: [f64; NB],
    /// Body masses.
    pub mass: [f64; NB],
    /// Body inertias about their CoM.
    pub inertia: [f64; NB],
    /// Shank body of each toe.
    pub toe_body: [usize; NTOE],
    /// Toe distance from the shank's origin (the knee) along the shank.
    pub toe_offset: [f64; NTOE],
    /// `ancestors[b]`: bitmask of the bodies on the path from the root to `b` (b included).
    pub ancestors: [u16; NB],
    /// Rotor inertia reflected to each coordinate, `a_k = N_k^2 J_rotor,k` \[kg m^2\]
    /// (MuJoCo's `armature`): added to the diagonal of M, `M_kk += a_k`, so inverse
    /// dynamics gains `a_k qdd_k` and the kinetic energy `a_k qd_k^2 / 2`
    /// (docs/limits.md, "Rotor inertia"). Zero for the base coordinates 0..2 always and,
    /// unless [`Model::with_armature`] sets them, for the joints; with every entry zero
    /// every result is bit for bit the model without rotors.
    pub armature: [f64; NQ],
}

impl Model {
    /// Build the tree; fails if a parameter is invalid.
    pub fn new(params: RobotParams) -> Result<Self> {
        params.validate()?;
        let p = &params;
        let joint_offset = [
            0.0, p.l_bB, p.l_bF, p.l1, p.l_bF, p.l1, 0.0, p.l1, 0.0, p.l1,
        ];
        let com_offset = [
            p.c_bB, p.c_bF, p.c1, p.c2, p.c1, p.c2, p.c1, p.c2, p.c1, p.c2,
        ];
        let mass = [
            p.m_bB, p.m_bF, p.m1, p.m2, p.m1, p.m2, p.m1, p.m2, p.m1, p.m2,
        ];
        let inertia = [
            p.J_bB, p.J_bF, p.J1, p.J2, p.J1, p.J2, p.J1, p.J2, p.J1, p.J2,
        ];
        let mut ancestors = [0u16; NB];
        for b in 0..NB {
            ancestors[b] = (1 << b)
                | if PARENT[b] == ROOT {
                    0
                } else {
                    ancestors[PARENT[b]]
                };
        }
        Ok(Model {
            params,
            joint_offset,
            com_offset,
            mass,
            inertia,
            toe_body: TOE_BODY,
            toe_offset: [p.l2; NTOE],
            ancestors,
            armature: [0.0; NQ],
        })
    }

    /// The model with the reflected rotor inertias `armature` of the nine joints
    /// (coordinates 3..11, in the order of [`COORDINATE_NAMES`]\[3..\]) \[kg m^2\]; fails
    /// (naming the joint, [`ARMATURE_NAMES`]) unless each is finite and in
    /// `[0, ARMATURE_MAX]`.
    pub fn with_armature(mut self, armature: [f64; NQ - 3]) -> Result<Self> {
        for (k, &a) in armature.iter().enumerate() {
            if !(a.is_finite() && (0.0..=ARMATURE_MAX).contains(&a)) {
                return Err(Error::InvalidParameter {
                    name: ARMATURE_NAMES[k],
                    value: a,
                    expected: "a reflected rotor inertia in [0, 1e12] kg m^2",
                });
            }
            self.armature[k + 3] = a;
        }
        Ok(self)
    }

    /// True if some joint has a non-zero rotor inertia ([`Model::armature`]).
    #[inline]
    pub fn has_armature(&self) -> bool {
        self.armature.iter().any(|&a| a != 0.0)
    }

    /// BQR3 (Table 4) with k_s = 0.
    pub fn bqr3() -> Self {
        Self::new(RobotParams::bqr3()).expect("BQR3 parameters are valid")
    }

    /// Coordinate index of the joint that moves body `b >= 1` (the root has 0, 1, 2).
    #[inline]
    pub const fn dof_of_body(b: usize) -> usize {
        if b == 0 {
            2
        } else {
            b + 2
        }
    }

    /// Whole-robot mass.
    pub fn total_mass(&self) -> f64 {
        self.mass.iter().sum()
    }
}

/// Calls the macro `$m!` with every pair `(i, j)` of bodies where `i` is on the path from
/// the root to `j` (`i = j` included), as integer literals: the couplings of M written out
/// for the constant tree (`mass_matrix.rs`, `lanes/dynamics_terms.rs`). Checked against [`PARENT`] by
/// `tests::ancestor_pairs_match_the_tree`.
macro_rules! with_ancestor_pairs {
    ($m:ident) => {
        $m!(
            (0, 0),
            (1, 1),
            (0, 1),
            (2, 2),
            (1, 2),
            (0, 2),
            (3, 3),
            (2, 3),
            (1, 3),
            (0, 3),
            (4, 4),
            (1, 4),
            (0, 4),
            (5, 5),
            (4, 5),
            (1, 5),
            (0, 5),
            (6, 6),
            (0, 6),
            (7, 7),
            (6, 7),
            (0, 7),
            (8, 8),
            (0, 8),
            (9, 9),
            (8, 9),
            (0, 9)
        )
    };
}
pub(crate) use with_ancestor_pairs;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ancestor_pairs_match_the_tree() {
        let mut expected = vec![];
        for j in 0..NB {
            let mut i = j;
            loop {
                expected.push((i, j));
                if PARENT[i] == ROOT {
                    break;
                }
                i = PARENT[i];
            }
        }
        macro_rules! collect {
            ($(($i:literal, $j:literal)),*) => { vec![$(($i, $j)),*] };
        }
        let listed: Vec<(usize, usize)> = with_ancestor_pairs!(collect);
        assert_eq!(expected, listed);
    }

    #[test]
    fn coordinate_tree_is_the_body_tree() {
        // linalg::DOF_PARENT (the sparsity pattern of M) follows from PARENT
        let mut dof_parent = [crate::linalg::NO_PARENT; NQ];
        dof_parent[1] = 0;
        dof_parent[2] = 1;
        for b in 1..NB {
            dof_parent[Model::dof_of_body(b)] = Model::dof_of_body(PARENT[b]);
        }
        assert_eq!(dof_parent, crate::linalg::DOF_PARENT);
    }
}
