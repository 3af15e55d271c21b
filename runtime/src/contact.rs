//! Foot-ground contact: viscoelastic vertical elements with viscous-band Coulomb friction.
