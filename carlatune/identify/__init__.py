"""Identification of a process loop and the classic tuning rules: the core of
``carlatune identify`` and of ``run``/``dry-run --start``, with no I/O of its own.

- :mod:`.record`: a recorded experiment (``t``, ``u``, ``pv``) and the checks that refuse
  data no model can be fitted to (no response, a limit reached, noise larger than the step);
- :mod:`.response`: the response of a model (FOPDT, SOPDT, integrating, each with dead
  time) to a recorded controller output;
- :mod:`.fit`: least squares of those responses on the recorded process value, the
  parameters' uncertainty, and the choice between the models;
- :mod:`.rules`: SIMC, lambda (IMC) and AMIGO, as ``Kc``, ``Ti``, ``Td`` and in the
  parallel form ``kp``, ``ki``, ``kd`` of the profiles;
- :mod:`.predict`: a rule's gains clipped to a profile's bounds and scored by simulating
  the model in closed loop through the profile's own trial and reward.
"""
