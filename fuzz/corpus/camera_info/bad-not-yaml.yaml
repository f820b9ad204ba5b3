image_width: [
