"""Controllers built on the model: translation (Procedure 1 and a closed-loop goal mode) and reshaping
(Procedure 2 and an exact method)."""
