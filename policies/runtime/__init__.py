"""What a companion computer needs to run a policy: the agent interface and the policy loader.

No torch here, ever: the companion side imports only this package.
"""

from policies.runtime.base import Policy, PolicyError, load_policy, policy_names
from sitl.interface import NO_SENSOR, Action, Observation

__all__ = [
    "NO_SENSOR",
    "Action",
    "Observation",
    "Policy",
    "PolicyError",
    "load_policy",
    "policy_names",
]
