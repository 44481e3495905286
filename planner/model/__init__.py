"""The system model of the paper, one vectorized function per physical quantity.

Models only: nothing here solves or does I/O. Units are SI and linear; each function's
docstring gives the paper's equation label (docs/model.md names equations by label).
"""

from planner.model.channels import (
    air_to_ground_gain,
    farthest_squared_distance,
    nearest_distance,
    robust_air_to_ground_gain,
    ground_to_ground_mean_gain,
    robust_relay_eavesdropper_gain,
    robust_relay_warden_gain,
    robust_source_warden_gain,
)
from planner.model.covertness import (
    covert_power_cap,
    design_covert_ratio,
    detection_error_probability,
    detection_ratio,
    scenario_covert_ratio,
)
from planner.model.efficiency import bits_per_joule, covert_secure_energy_efficiency
from planner.model.energy import (
    induced_power_exact,
    maximum_range_speed,
    minimum_power_speed,
    parasite_drag_coefficient,
    propulsion_energy,
    propulsion_power,
    propulsion_power_exact,
    propulsion_power_paper,
    propulsion_power_slope,
)
from planner.model.kinematics import (
    segment_air_speeds,
    segment_durations,
    segment_lengths,
    segment_speeds,
    segment_velocities,
    slot_durations,
    transition_accelerations,
    waypoint_accelerations,
)
from planner.model.rates import (
    average_rate_lower_bound,
    jamming_power_in_rate,
    phase1_average_rate,
    phase1_rate_lower_bound,
    phase2_average_rate,
    phase2_secrecy_rate_lower_bound,
    secrecy_capacity_term,
)

__all__ = [name for name in dir() if not name.startswith("_")]
