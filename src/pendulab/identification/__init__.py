"""Identification from test data: DC-motor resistance and torque constant from bench tests (:mod:`.motor`),
excitation signals (:mod:`.excitation`), joint friction from a recorded run through the sliding-mode
observer (:mod:`.friction`), and a model against a recorded run: its validation and the parameters fitted to
the run's logs (:mod:`.logs`)."""
