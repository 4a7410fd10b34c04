"""Figures: plots of results, fits, ensembles and designs (:mod:`.plots`), and the 3D animation drawn from
the model's own kinematics (:mod:`.animation`: HTML player, MP4, GIF)."""
