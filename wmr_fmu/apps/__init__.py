"""The application layer: the end-to-end demo and the three command lines (``wmr-fmu``,
``co-sim``, ``can-bridge``). The only layer that imports models, FMI, co_sim and can_bridge."""
