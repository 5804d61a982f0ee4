//! Leg-by-leg terrain check of any mission (issue 4). STATUS: skeleton; the flyable-mission work fills it in.
