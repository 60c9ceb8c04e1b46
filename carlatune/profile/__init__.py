"""Machine profiles: YAML files that describe one tuning job, validated on load."""

from carlatune.profile.load import builtin_names, load_profile, parse_profile, profile_hash
from carlatune.profile.model import Profile

__all__ = ["Profile", "builtin_names", "load_profile", "parse_profile", "profile_hash"]
