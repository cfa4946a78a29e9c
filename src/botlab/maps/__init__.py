"""The floor's maps: the occupancy grid type with the one world <-> cell rule, map files (the
lab's ``.map``, ROS ``.yaml`` + ``.pgm``, ``.png``), maze carving, ray casting and the map picture. Imported by sim, slam,
planning, the GUI and the bridges alike; imports nothing of theirs."""

from botlab.maps.grid import MapFileError, OccupancyGrid, cell_coordinate, cell_to_world, world_to_cell

__all__ = ["MapFileError", "OccupancyGrid", "cell_coordinate", "cell_to_world", "world_to_cell"]
