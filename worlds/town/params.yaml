# Deployment parameters for driving the town (rulelang drive --params): cruise at the
# streets' 40 km/h limit instead of the rules' default 9 m/s, and pass at the country
# road's 50 km/h. Only speeds change; every distance and time of the rules stays as shipped.
start: {cruise_speed: 11.1}
selector: {default_speed: 11.1}
traffic_light: {proceed_speed: 11.1}
overtaking: {desired_speed: 11.1, overtaking_speed: 13.8}
