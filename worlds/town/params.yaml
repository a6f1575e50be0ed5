# Deployment parameters for driving the town (rulelang drive --params). The shipped rules
# already drive at each road's speed limit; these raise the speeds the behaviours set on
# their own: through a green light at the streets' 40 km/h, and passing at the country
# road's 50 km/h. Every distance and time of the rules stays as shipped.
traffic_light: {proceed_speed: 11.1}
overtaking: {desired_speed: 11.1, overtaking_speed: 13.8}
