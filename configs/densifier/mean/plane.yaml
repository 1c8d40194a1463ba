# A least-squares plane in (row, col) through each window's data.
_target_: fusionnet.densify.PlaneMean
