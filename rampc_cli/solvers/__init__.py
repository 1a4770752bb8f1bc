"""Numerical optimal control: the OCP statement (ocp) apart from its transcriptions
(condensed QP, multiple-shooting NLP, min-max QP, explicit mp-QP)."""
