"""fusionnet: LiDAR + wide-angle camera fusion with uncertainty (De Silva et al., Sensors 2018).

Subpackages follow the data flow ``geometry -> densify -> fsd/ogm -> metrics``;
``data`` holds readers and the scenario simulator.
"""

__version__ = "0.1.0"
