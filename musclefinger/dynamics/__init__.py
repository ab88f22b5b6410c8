"""Forward dynamics: discrete mechanics (:mod:`.discrete`), the variational integrator
(:mod:`.variational`, running the step built in :mod:`.variational_step`), classic
Runge-Kutta comparators (:mod:`.classic`), the trajectory container (:mod:`.trajectory`),
joint-torque schedules (:mod:`.schedules`), the residual scales (:mod:`.scales`) and
balance diagnostics (:mod:`.balance`)."""

from .balance import Balance, balance, balance_joint
from .classic import simulate_classic
from .discrete import DiscreteMechanics
from .scales import generalized_force_scale, momentum_scale, tendon_frequency
from .schedules import JointTorqueSchedule
from .trajectory import ActivationSchedule, Trajectory
from .variational import VariationalIntegrator, simulate_variational
from .wrenches import ExternalWrenchSchedule

__all__ = ["ActivationSchedule", "Balance", "DiscreteMechanics", "ExternalWrenchSchedule",
           "JointTorqueSchedule",
           "Trajectory", "VariationalIntegrator", "balance", "balance_joint",
           "generalized_force_scale", "momentum_scale", "tendon_frequency", "simulate_classic",
           "simulate_variational"]
