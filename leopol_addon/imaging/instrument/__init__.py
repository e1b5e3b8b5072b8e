"""The observation as built: telescope and atmosphere (PSF, seeing), polarimeter (four
analysers, DoFP mosaic, division of time), detector, and :func:`~.observe.observe_image` /
:func:`~.observe.observe_light_curve` tying them to a rendered image or a light curve."""
