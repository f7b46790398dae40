"""The shipped missions, installed with apf_mav as ``apf_mav.missions`` (list them with
``apf-mav missions``; fly one by its name, e.g. ``apf-mav fly demo``)."""
