set terminal pngcairo size 1200,900 font 'Sans,11'
set output 'docs/figures/fast-s25-trajectories.png'
set title 'Flight paths of the deterministic policies from (45, 0), 12 start headings'
set xlabel 'x (nmi east)'
set ylabel 'y (nmi north)'
set size ratio -1
set xrange [-5:*]
set yrange [*:*]
set grid
set key outside right top
set object 1 circle at 20,0 size 6 fc rgb 'red' lw 2 front
set object 2 circle at 20,0 size 0.5 fillstyle solid fc rgb 'red' front
set arrow from first 0,graph 0 to first 0,graph 1 nohead dt 2 lc rgb 'gray40'
plot for [i=0:11] 'docs/figures/fast-s25-trajectories.png.dat' index i using 1:2 with lines lw 1.5 lc rgb '#ff7f0e' notitle, NaN with lines lw 2 lc rgb '#ff7f0e' title 'SAC', for [i=12:23] 'docs/figures/fast-s25-trajectories.png.dat' index i using 1:2 with lines lw 1.5 lc rgb '#1f77b4' notitle, NaN with lines lw 2 lc rgb '#1f77b4' title 'DESAC'
