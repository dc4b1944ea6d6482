set terminal pngcairo size 1200,560 font 'Sans,11'
set output 'docs/figures/fast-s25-uncertainty.png'
set multiplot layout 1,2 title 'DESAC uncertainty at heading due west, a = pi(s): runs/desac-fast-s25-seed1/checkpoint.pt'
set xlabel 'x (nmi)'
set ylabel 'y (nmi)'
set size ratio -1
set xrange [0:45]
set yrange [-20:20]
set palette defined (0 '#2c7bb6', 0.5 '#ffffbf', 1 '#d7191c')
set colorbox
set object 1 circle at 20,0 size 6 front fs empty border lc rgb 'black' lw 1.5
set title 'epistemic u_e'
plot 'docs/figures/fast-s25-uncertainty.png.dat' using 1:2:3 with image notitle
set title 'aleatoric u_a'
plot 'docs/figures/fast-s25-uncertainty.png.dat' using 1:2:4 with image notitle
unset multiplot
