"""fgrasp_core: what every package of friction-grasp shares, at the bottom of the
import chain (fgrasp_core <- friction_model <- meshing <- grasp_service <- robot_bridge
<- fgrasp_app): the user-input error and argument checks, bounded JSON reading, PLY,
atomic output files, lazy package exports, command-line helpers, one zenoh
session/config builder, and numeric tolerances. Nothing here imports another package
of the project; nothing heavier than numpy loads at import.
"""
