"""Dynamic identification of closed-loop robots from measured motions and torques.

- ``regressor``: the projected equations ``N tau = Y(q, v, a) pi + F(v) phi``, linear in
  the standard inertial parameters of every body of the tree and in friction
  (:func:`regressor`, :class:`Regressor`);
- ``base``: the base parameters, by QR with column pivoting of the regressor stacked
  over random closed samples (:func:`base_parameters`, :class:`BaseParameters`);
- ``logs``: a recorded log (CSV, or an ``inverse-dynamics`` / ``simulate`` output
  folder) turned into a closed motion and torques: filtering, differentiation,
  decimation (:func:`read_log`, :class:`Log`);
- ``estimate``: ordinary and weighted least squares with standard deviations, the
  excitation check, the physically consistent estimate (cvxpy, optional);
- ``consistent``: physically consistent parameters (pseudo-inertias PSD; cvxpy);
- ``identify``: the whole chain (:func:`identify`, :class:`IdentificationResult`);
- ``robot_folder``: an identified robot folder (URDF inertias); ``outputs``: the files;
- ``excite``: periodic excitation motions (finite Fourier series) minimising the
  condition number of the base regressor.

May import: the foundation, ``kernels``, ``model``, ``trajectories``, ``kinematics``,
``importers``, ``dynamics``, ``simulation``, ``report`` (it sits beside ``studies``,
whose modules it does not use; docs/design.md).
"""
