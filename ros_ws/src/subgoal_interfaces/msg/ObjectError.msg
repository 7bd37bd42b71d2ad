# How far one object ended from its goal (a run's or mission's result).

string id
float64 position_error          # m, centre to goal centre
float64 angle_error             # rad, absolute, wrapped to [0, pi]
bool at_goal                    # within the run's tolerances
