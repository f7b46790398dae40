"""apf_mav."""
