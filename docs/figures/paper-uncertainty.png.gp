set terminal pngcairo size 1200,560 font 'Sans,11'
set output 'docs/figures/paper-uncertainty.png'
set multiplot layout 1,2 title 'DESAC uncertainty at heading due west, a = pi(s); grey: its flight paths (radar off)'
set xlabel 'x (nmi)'
set ylabel 'y (nmi)'
set size ratio -1
set xrange [0:45]
set yrange [-20:20]
set palette defined (0 '#2c7bb6', 0.5 '#ffffbf', 1 '#d7191c')
set colorbox
set object 1 circle at 20,0 size 6.44 front fs empty border lc rgb 'black' lw 2
set object 2 circle at 20,0 size 0.5 fillstyle solid fc rgb 'black' front
set label 1 'radar: p_d = 1%/step at scale 9' at 20,-7.64 center front tc rgb 'black' font ',9'
set title 'epistemic u_e(s, pi(s))'
set cblabel 'u_e'
plot 'docs/figures/paper-uncertainty.png.dat' using 1:2:3 with image notitle, for [i=0:11] 'docs/figures/paper-uncertainty.png.paths.dat' index i using 1:2 with lines lw 1 lc rgb 'gray20' notitle
set title 'aleatoric u_a(s, pi(s))'
set cblabel 'u_a'
plot 'docs/figures/paper-uncertainty.png.dat' using 1:2:4 with image notitle, for [i=0:11] 'docs/figures/paper-uncertainty.png.paths.dat' index i using 1:2 with lines lw 1 lc rgb 'gray20' notitle
unset multiplot
