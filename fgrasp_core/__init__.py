"""fgrasp_core: what every package of friction-grasp shares, at the bottom of the
import chain (fgrasp_core <- friction_model <- meshing <- grasp_service <- robot_bridge
<- fgrasp_app): the user-input error and argument checks, bounded JSON reading, PLY,
atomic output files, lazy package exports, command-line helpers, one zenoh
session/config builder, numeric tolerances and the base of the parameter objects.
Nothing here imports another package of the project; importing a module loads at most
numpy (zenoh only inside the functions that open a session).
"""
