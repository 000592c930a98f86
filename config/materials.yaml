# Materials known to shatter, by name. SI units throughout:
#   density kg/m^3, youngs_modulus Pa, tensile_strength and compressive_strength Pa,
#   fracture_toughness Pa*m^0.5 (K_IC), default_thickness m, poisson_ratio unitless.
# behaviour: brittle (rendered as rigid fragments, spring dynamics behind) or
#   ductile (the deformed shell itself is rendered); paper section 4.2.4.
# Values are typical room-temperature handbook figures; each names its source.
# A user file with the same layout can add or override materials
# (config key `materials_file`, or `--materials FILE`).

porcelain:
  # Callister & Rethwisch, Materials Science and Engineering, 10th ed., Appendix B
  # (porcelain: E 70 GPa, nu 0.17-0.2); CES EduPack "Porcelain": density 2300-2500,
  # flexural strength 40-70 MPa, K_IC 1.0-1.4 MPa m^0.5.
  density: 2400.0
  youngs_modulus: 7.0e10
  poisson_ratio: 0.2
  tensile_strength: 4.0e7
  compressive_strength: 5.0e8
  fracture_toughness: 1.0e6
  behaviour: brittle
  default_thickness: 0.004
  color: [0.95, 0.95, 0.92, 1.0]

soda_lime_glass:
  # Callister & Rethwisch, 10th ed., Appendix B, "Glass, soda-lime": density 2500,
  # E 69 GPa, nu 0.23, flexural strength 69 MPa, K_IC 0.75 MPa m^0.5.
  density: 2500.0
  youngs_modulus: 6.9e10
  poisson_ratio: 0.23
  tensile_strength: 6.9e7
  compressive_strength: 1.0e9
  fracture_toughness: 7.5e5
  behaviour: brittle
  default_thickness: 0.002
  color: [0.75, 0.88, 0.95, 0.4]

ceramic_tile:
  # EN 14411 / ISO 13006, dry-pressed tile group BIa: modulus of rupture >= 35 MPa;
  # density 2300 and E 50 GPa from CES EduPack "Stoneware"; K_IC 1.0 MPa m^0.5.
  density: 2300.0
  youngs_modulus: 5.0e10
  poisson_ratio: 0.2
  tensile_strength: 3.5e7
  compressive_strength: 4.0e8
  fracture_toughness: 1.0e6
  behaviour: brittle
  default_thickness: 0.008
  color: [0.78, 0.45, 0.32, 1.0]

abs_plastic:
  # Callister & Rethwisch, 10th ed., Appendix B, "Acrylonitrile butadiene styrene":
  # density 1050-1070, E 2.1-2.4 GPa, tensile strength 27.6-55.2 MPa; nu 0.35 and
  # K_IC 2-4 MPa m^0.5 from the Polymer Data Handbook (Mark, 2009).
  density: 1050.0
  youngs_modulus: 2.3e9
  poisson_ratio: 0.35
  tensile_strength: 4.0e7
  compressive_strength: 7.0e7
  fracture_toughness: 3.0e6
  behaviour: ductile
  default_thickness: 0.0025
  color: [0.2, 0.35, 0.8, 1.0]

acrylic:
  # Callister & Rethwisch, 10th ed., Appendix B, "Poly(methyl methacrylate)":
  # density 1190, E 2.24-3.24 GPa, nu 0.37-0.44, tensile strength 48.3-72.4 MPa,
  # K_IC 0.7-1.6 MPa m^0.5.
  density: 1190.0
  youngs_modulus: 3.1e9
  poisson_ratio: 0.37
  tensile_strength: 6.5e7
  compressive_strength: 1.1e8
  fracture_toughness: 1.0e6
  behaviour: brittle
  default_thickness: 0.003
  color: [0.9, 0.95, 1.0, 0.5]

aluminium:
  # ASM Handbook Vol. 2 / Callister Appendix B, alloy 6061-T6: density 2700,
  # E 69 GPa, nu 0.33, yield 276 MPa, ultimate tensile strength 310 MPa,
  # K_IC 29 MPa m^0.5.
  density: 2700.0
  youngs_modulus: 6.9e10
  poisson_ratio: 0.33
  tensile_strength: 3.1e8
  compressive_strength: 3.1e8
  fracture_toughness: 2.9e7
  behaviour: ductile
  default_thickness: 0.001
  color: [0.77, 0.78, 0.8, 1.0]

steel:
  # Callister & Rethwisch, 10th ed., Appendix B, plain carbon steel AISI 1020
  # (hot rolled): density 7850, E 207 GPa, nu 0.30, UTS 380 MPa; K_IC > 50 MPa m^0.5.
  # Used for projectiles and hammers; practically unbreakable here.
  density: 7850.0
  youngs_modulus: 2.07e11
  poisson_ratio: 0.3
  tensile_strength: 3.8e8
  compressive_strength: 3.8e8
  fracture_toughness: 5.0e7
  behaviour: ductile
  default_thickness: 0.005
  color: [0.55, 0.56, 0.58, 1.0]
